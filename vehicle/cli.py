"""The ``cotrack`` command: a dispatcher over the entry-point registry (vehicle/commands.py)."""

from __future__ import annotations

import os
import sys

# BLAS on one thread unless the environment says otherwise, set before numpy loads it: the matrices
# here are 2x2 to 5x5 and the arrays' blocks small, below OpenBLAS's threading sizes, so its threads
# only cost their start (0.04 s CPU of every command's numpy import) and spin on a vehicle's cores
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

from vehicle.commands import EXIT_USAGE, available, load  # noqa: E402 (after the BLAS setting)
from vehicle.config.errors import ConfigError  # noqa: E402


def _usage(names: dict[str, str]) -> str:
    lines = ["usage: cotrack COMMAND [options]", "", "commands:"]
    for name in sorted(names):
        try:
            lines.append(f"  {name:<10} {load(name).help}")
        except Exception as exc:  # a broken plugin must not hide the others
            lines.append(f"  {name:<10} (unavailable: {exc})")
    lines.append("")
    lines.append("'cotrack COMMAND --help' for the options of one command.")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    names = available()
    if not args or args[0] in ("-h", "--help", "help"):
        print(_usage(names))
        return 0 if args else EXIT_USAGE
    name, rest = args[0], args[1:]
    if name not in names:
        print(f"cotrack: error: unknown command {name!r}; available: {', '.join(sorted(names))}", file=sys.stderr)
        return EXIT_USAGE
    try:
        return load(name).main(rest)
    except ConfigError as exc:
        print(f"cotrack: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
