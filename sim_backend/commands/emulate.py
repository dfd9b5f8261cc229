"""``cotrack emulate KIND ...``: run a device emulator stand-alone on real sockets or ptys
(for a bench: hardware-in-loop). Each kind's stand-alone runner is
``sim_backend/devices/<kind>/standalone.py``, function ``main``."""

from __future__ import annotations

import importlib
import sys

from vehicle.commands import Command

EMULATORS = {
    "array": "sim_backend.devices.hydrophone_array.standalone",
    "modem": "sim_backend.devices.micromodem.standalone",
}


def _main(argv: list[str]) -> int:
    if not argv or argv[0] in ("-h", "--help") or argv[0] not in EMULATORS:
        print(f"usage: cotrack emulate {{{','.join(sorted(EMULATORS))}}} [options]   "
              "('cotrack emulate KIND --help' for the options)", file=sys.stderr)
        return 0 if argv and argv[0] in ("-h", "--help") else 2
    try:
        module = importlib.import_module(EMULATORS[argv[0]])
    except ImportError as exc:
        print(f"cotrack: error: no emulator for {argv[0]!r} in this build ({exc})", file=sys.stderr)
        return 2
    return int(module.main(argv[1:]))


COMMAND = Command("emulate", "run a device emulator stand-alone for a bench: " + ", ".join(sorted(EMULATORS)), _main)
