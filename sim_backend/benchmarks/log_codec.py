"""``cotrack benchmark log``: the run log's encoder and decoder, side by side (issue 11).

The records of a short claytor-lake mission at modem level (every topic the mission logs, in
its proportions) are encoded as the log's lines by the standard library's ``json`` (strict, as
the log once was), by orjson (what ``vehicle.log.LogWriter`` uses), and by msgspec when it is
installed (it is not a dependency: the comparison that chose orjson), and decoded back by
``json.loads`` and ``orjson.loads`` (``vehicle.log.read_log``'s parser); then the whole writer
(``LogWriter.write`` to memory) and the whole reader (``read_log`` of the written file). CPU
microseconds per record, best of interleaved rounds, each as a ratio to the standard library.
"""

from __future__ import annotations

import importlib
import io
import json
import tempfile
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import orjson

from sim_backend.benchmarks.timing import best_of, header, ratio
from sim_backend.runner import Simulation
from sim_backend.scenario import load_scenario
from vehicle.log import LogWriter, read_log


class _Keeping(LogWriter):
    """A log writer to memory that also keeps every publication it wrote."""

    def __init__(self) -> None:
        super().__init__(stream=io.StringIO())
        self.kept: list[tuple[float, str, Any, Any]] = []

    def write(self, t_s: float, node: str, topic: Any, msg: Any) -> None:
        self.kept.append((t_s, node, topic, msg))
        super().write(t_s, node, topic, msg)


def _records(duration_s: float) -> tuple[list[list[Any]], list[tuple[float, str, Any, Any]]]:
    """The rows of a mission's log (as lists) and its (t, node, topic, message) publications."""
    sc = replace(load_scenario("claytor-lake"), duration_s=duration_s)
    buf = io.StringIO()
    log = _Keeping()
    log._stream = buf
    sim = Simulation(sc, log)
    try:
        sim.run()
    finally:
        sim.close()
    log.close()
    rows = [json.loads(line) for line in buf.getvalue().splitlines() if not line.startswith('["#topic"')]
    return rows, log.kept


def run(duration_s: float = 600.0, rounds: int = 5) -> str:
    rows, published = _records(duration_s)
    safe = json.JSONEncoder(separators=(",", ":")).encode  # NaN as the log writes it is a string already
    fast = orjson.dumps
    opt = orjson.OPT_APPEND_NEWLINE | orjson.OPT_SERIALIZE_NUMPY
    lines = [fast(r, option=opt) for r in rows]
    texts = [line.decode() for line in lines]
    cases: dict[str, Callable[[], object]] = {
        "encode: json (standard library)": lambda: [(safe(r) + "\n").encode() for r in rows],
        "encode: orjson": lambda: [fast(r, option=opt) for r in rows],
        "decode: json.loads": lambda: [json.loads(t) for t in texts],
        "decode: orjson.loads": lambda: [orjson.loads(b) for b in lines],
    }
    try:
        msgspec: Any = importlib.import_module("msgspec")
        enc = msgspec.json.Encoder().encode
        cases["encode: msgspec (not a dependency)"] = lambda: [enc(r) + b"\n" for r in rows]
    except ImportError:
        pass

    def writer() -> None:
        log = LogWriter(stream=io.StringIO())
        for t_s, node, topic, msg in published:
            log.write(t_s, node, topic, msg)
        log.close()

    with tempfile.TemporaryDirectory(prefix="cotrack-bench-log-") as tmp:
        path = Path(tmp) / "log.jsonl"
        log = LogWriter(path)
        for t_s, node, topic, msg in published:
            log.write(t_s, node, topic, msg)
        log.close()
        cases["LogWriter.write (orjson, to memory)"] = writer
        cases["read_log (orjson, from a file)"] = lambda: sum(1 for _ in read_log(path))
        n = len(rows)
        t = best_of(cases, rounds, dict.fromkeys(cases, n))
    ref = {"encode": t["encode: json (standard library)"], "decode": t["decode: json.loads"]}
    out = [header(f"log codec: {n} records of a {duration_s:.0f} s claytor-lake mission at modem level", rounds),
           f"{'what':<40}{'CPU us/record':>14}{'wall us':>9}{'x stdlib':>10}"]
    for name, tm in t.items():
        base = ref["decode"] if name.startswith(("decode", "read_log")) else ref["encode"]
        out.append(f"{name:<40}{tm.cpu_us_per_call:>14.2f}{tm.wall_us_per_call:>9.2f}{ratio(tm, base):>10.2f}")
    return "\n".join(out) + "\n"
