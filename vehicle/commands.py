"""The command registry (design.md, The vehicle process).

Subcommands of ``cotrack`` are found through the ``cotrack.commands`` entry-point group:
the flight package registers ``config`` (and later ``run``, ``probe``), ``sim_backend``
registers ``sim``, ``scenario``, ``plot`` and ``benchmark``. A flight install without
``sim_backend`` simply lists fewer commands; no flight module imports it.
"""

from __future__ import annotations

import argparse
import functools
import importlib
import importlib.util
import sys
from collections.abc import Callable
from dataclasses import dataclass
from importlib.metadata import EntryPoint, entry_points
from typing import Any

from vehicle.config.errors import ConfigError

GROUP = "cotrack.commands"
EXIT_USAGE = 2


@dataclass(frozen=True)
class Command:
    name: str
    help: str
    main: Callable[[list[str]], int]


def lazy_main(module: str, attr: str = "_main") -> Callable[[list[str]], int]:
    """A command's ``main`` that imports ``module`` only when the command runs: a command declared
    with it in a light module costs ``cotrack --help`` nothing of what the command needs."""

    def main(argv: list[str]) -> int:
        return int(getattr(importlib.import_module(module), attr)(argv))

    return main


@functools.lru_cache(maxsize=1)
def _registered() -> tuple[EntryPoint, ...]:
    """The group's entry points, read once a process (each read scans every installed
    distribution's metadata, about 2 ms; ``cotrack --help`` loads every command)."""
    return tuple(entry_points(group=GROUP))


def available() -> dict[str, str]:
    """Command name -> entry-point target, without importing anything. A command whose package
    is not installed (``sim_backend`` on a flight install) is not listed."""
    out = {}
    for ep in _registered():
        top = ep.value.split(":")[0].split(".")[0]
        if importlib.util.find_spec(top) is not None:
            out[ep.name] = ep.value
    return out


def load(name: str) -> Command:
    for ep in _registered():
        if ep.name == name:
            cmd = ep.load()
            if not isinstance(cmd, Command):
                raise TypeError(f"entry point {name!r} ({ep.value}) is not a cotrack Command")
            return cmd
    raise KeyError(name)


def parser(prog: str, description: str) -> argparse.ArgumentParser:
    return argparse.ArgumentParser(prog=f"cotrack {prog}", description=description)


def config_error_exit(exc: ConfigError) -> int:
    """A bad config or scenario: one line naming file, key, expected and found; status 2."""
    print(f"cotrack: error: {exc}", file=sys.stderr)
    return EXIT_USAGE


def check_file(path: str, load: Callable[[str], object], describe: Callable[[Any], str]) -> int:
    """``cotrack config|scenario check FILE``: validate a file; a bad one gets the usual
    one-line error and status 2, a good one a line saying what it holds."""
    try:
        obj = load(path)
    except ConfigError as exc:
        return config_error_exit(exc)
    print(f"{path}: ok ({describe(obj)})")
    return 0


def dispatch_by_kind(command: str, table: dict[str, str], argv: list[str]) -> int:
    """``cotrack COMMAND KIND ...``: hand the rest of the line to ``table[KIND]``'s ``main``
    (imported only then, so a build without that device kind still lists the others)."""
    kinds = ",".join(sorted(table))
    if not argv or argv[0] in ("-h", "--help") or argv[0] not in table:
        print(f"usage: cotrack {command} {{{kinds}}} [options]   ('cotrack {command} KIND --help' for the options)",
              file=sys.stderr)
        return 0 if argv and argv[0] in ("-h", "--help") else EXIT_USAGE
    try:
        module = importlib.import_module(table[argv[0]])
    except ImportError as exc:
        print(f"cotrack: error: no {command} for {argv[0]!r} in this build ({exc})", file=sys.stderr)
        return EXIT_USAGE
    return int(module.main(argv[1:]))
