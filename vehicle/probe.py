"""``cotrack probe KIND URI ...``: listen to a real (or emulated) device through its real
driver and print what it decodes, one line per event (``--json`` for objects). Each device
kind's probe lives beside its driver (``drivers/<kind>/probe.py``, function ``main``)."""

from __future__ import annotations

import importlib
import sys

from vehicle.commands import Command

PROBES = {
    "array": "drivers.hydrophone_array.probe",
    "modem": "drivers.micromodem.probe",
}


def _main(argv: list[str]) -> int:
    if not argv or argv[0] in ("-h", "--help") or argv[0] not in PROBES:
        print(f"usage: cotrack probe {{{','.join(sorted(PROBES))}}} URI [options]   "
              "('cotrack probe KIND --help' for the options)", file=sys.stderr)
        return 0 if argv and argv[0] in ("-h", "--help") else 2
    try:
        module = importlib.import_module(PROBES[argv[0]])
    except ImportError as exc:
        print(f"cotrack: error: no probe for {argv[0]!r} in this build ({exc})", file=sys.stderr)
        return 2
    return int(module.main(argv[1:]))


COMMAND = Command("probe", "print what a device's real driver decodes: " + ", ".join(sorted(PROBES)), _main)
