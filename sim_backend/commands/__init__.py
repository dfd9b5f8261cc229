"""The simulation's ``cotrack`` subcommands, registered as entry points."""
