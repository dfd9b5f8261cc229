"""The ``cotrack`` command: a dispatcher over the entry-point registry (vehicle/commands.py)."""

from __future__ import annotations

import sys

from vehicle.commands import EXIT_USAGE, available, load
from vehicle.config.schema import ConfigError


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
