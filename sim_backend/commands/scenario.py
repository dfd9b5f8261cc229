"""``cotrack scenario``: print a complete, commented scenario, list or check scenarios."""

from __future__ import annotations

import sys

from vehicle.commands import Command, check_file, parser

TITLE = """cotrack scenario: the world a simulated mission runs in, and the vehicle config
every AUV of the team runs (under 'vehicle:', the same keys as 'cotrack config --example').
Run it with: cotrack sim FILE --out runs/NAME
"""


def _main(argv: list[str]) -> int:
    p = parser("scenario", "Print an example scenario (--example), list shipped ones, or check a file.")
    p.add_argument("--example", action="store_true", help="print a complete, commented scenario")
    p.add_argument("--list", action="store_true", help="list the shipped scenarios")
    p.add_argument("args", nargs="*", metavar="[check] FILE",
                   help="validate a scenario file or shipped name ('check FILE', as for cotrack config, or just FILE)")
    a = p.parse_args(argv)
    from sim_backend.scenario import SCENARIO_DIR, Scenario, load_scenario  # when run (cotrack --help stays light)
    from vehicle.config.schema import example_yaml

    target = a.args[1:] if a.args[:1] == ["check"] else a.args
    if len(target) > 1:
        p.error(f"one scenario to check, got {target}")
    if a.example:
        sys.stdout.write(example_yaml(Scenario, TITLE))
        return 0
    if a.list:
        for f in sorted(SCENARIO_DIR.glob("*.yaml")):
            sc = load_scenario(str(f))
            print(f"{f.stem:<16} {sc.description}")
        return 0
    if target:
        return check_file(target[0], load_scenario, lambda sc: f"{len(sc.vehicles)} vehicles, {sc.duration_s:g} s")
    p.print_usage(sys.stderr)
    return 2


COMMAND = Command("scenario", "print an example scenario, list or check scenarios", _main)
