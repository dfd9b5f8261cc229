"""``cotrack keygen FILE``: write a new random team key (issue 7, item 4).

The key is 32 bytes from the operating system's random source (``secrets``), written as
64 hex digits and a newline (the one format :mod:`vehicle.comms.keyfile` reads), with mode
0600. An existing FILE is left alone unless ``--force`` is given; then the new key replaces
it atomically. Copy the file to every vehicle of the team and point ``comms.key_file`` at it.
Exit status 2 (one line on stderr) when the file cannot be written.
"""

from __future__ import annotations

import sys

from vehicle.commands import EXIT_USAGE, Command, parser


def _main(argv: list[str]) -> int:
    p = parser("keygen", "Write a new random team key (64 hex digits, mode 0600) to FILE.")
    p.add_argument("file", help="where to write the key, e.g. team.key")
    p.add_argument("--force", action="store_true", help="replace FILE if it exists")
    a = p.parse_args(argv)
    from vehicle.comms.keyfile import write_key  # here, not at import: `cotrack --help` loads every command

    try:
        write_key(a.file, force=a.force)
    except FileExistsError:
        print(f"cotrack: error: {a.file}: exists; not overwritten (--force replaces it, and every vehicle "
              "then needs the new key)", file=sys.stderr)
        return EXIT_USAGE
    except OSError as exc:
        print(f"cotrack: error: {a.file}: cannot write the key: {exc.strerror or exc}", file=sys.stderr)
        return EXIT_USAGE
    print(f"{a.file}: new team key written (mode 0600); copy it to every vehicle of the team and set "
          "comms.key_file to its path")
    return 0


COMMAND = Command("keygen", "write a new random team key file", _main)
