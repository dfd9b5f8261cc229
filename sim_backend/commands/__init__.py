"""The simulation's ``cotrack`` subcommands, registered as entry points.

``sim``, ``replay``, ``study`` and ``bench`` are declared here, with their implementations
(``sim_backend/commands/sim.py``: the runner, the world, every device level; ``replay.py``: the
vehicle's composition root; ``study.py``: the runner; ``sim_backend/bench/command.py``) imported
only when they run, so that ``cotrack --help`` stays light.
"""

from vehicle.commands import Command, lazy_main

SIM = Command("sim", "run a simulated team mission and write its log, metrics and figures",
              lazy_main("sim_backend.commands.sim"))
REPLAY = Command("replay", "feed a run's raw device log back through the real drivers; compare the decisions",
                 lazy_main("sim_backend.commands.replay"))
STUDY = Command("study", "Monte Carlo over seeds, parameter grids and random mission families",
                lazy_main("sim_backend.commands.study"))
BENCH = Command("bench", "serve a scenario's devices on their wire protocols for cotrack run (hardware in loop)",
                lazy_main("sim_backend.bench.command"))
