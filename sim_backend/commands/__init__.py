"""The simulation's ``cotrack`` subcommands, registered as entry points.

``sim``, ``bench``, ``replay`` and ``study`` are declared here, each with its implementation (the
runner, the world, every device level) imported only when it runs, so that ``cotrack --help``
stays light.
"""

from vehicle.commands import Command, lazy_main

SIM = Command("sim", "run a simulated team mission and write its log, metrics and figures",
              lazy_main("sim_backend.commands.sim"))
BENCH = Command("bench", "serve a scenario's devices on their wire protocols for cotrack run (hardware in loop)",
                lazy_main("sim_backend.bench.command"))
REPLAY = Command("replay", "feed a run's raw device log back through the real drivers; compare the decisions",
                 lazy_main("sim_backend.commands.replay"))
STUDY = Command("study", "Monte Carlo over seeds, parameter grids and random mission families",
                lazy_main("sim_backend.commands.study"))
