"""The simulation's ``cotrack`` subcommands, registered as entry points.

``sim`` is declared here, with its implementation (``sim_backend/commands/sim.py``: the runner, the
world, every device level) imported only when it runs, so that ``cotrack --help`` stays light.
"""

from vehicle.commands import Command, lazy_main

SIM = Command("sim", "run a simulated team mission and write its log, metrics and figures",
              lazy_main("sim_backend.commands.sim"))
