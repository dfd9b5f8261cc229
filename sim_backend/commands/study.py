"""``cotrack study``: Monte Carlo over seeds, parameter grids and mission families.

    cotrack study claytor-lake --runs 20 --vary comms.loss=0.3,0.5 --out runs/study-loss
    cotrack study --family random --runs 200 --seed0 1000 --vary vehicle.control.law=gradient,rhc
    cotrack study --family random --runs 50 --executor dask://127.0.0.1:8786

Runs go through a ``concurrent.futures`` executor: local processes by default (``--workers``),
or a Dask distributed cluster (``--executor dask://HOST:PORT``; the optional extra
``cotrack[dask]``). Writes ``runs.csv`` (every run with its seed and the ``cotrack sim``
command that re-runs it), ``summary.txt`` (the table printed at the end) and the figures
(``sim_backend.study_plots``) to ``--out``; with ``--keep-logs`` the run directory of every
failed run is kept under ``--out/failed/``.
"""

from __future__ import annotations

import csv
import math
import sys
from collections import Counter
from collections.abc import Callable
from concurrent.futures import Executor, Future
from pathlib import Path
from typing import Any

from sim_backend.overrides import parse_value
from sim_backend.runner import COMMS_LEVELS, FIDELITIES
from sim_backend.study import CSV_FIELDS, local_executor, make_tasks, run_study
from vehicle.commands import config_error_exit, parser
from vehicle.config.schema import ConfigError

REASONS = ("geometry", "separation", "broadside", "source_error", "clearance", "standoff", "speed", "crashed")


def parse_vary(text: str) -> tuple[str, list[Any]]:
    key, sep, raw = text.partition("=")
    if not sep or not key.strip() or not raw.strip():
        raise ConfigError("--vary", text, "KEY=V1,V2,...", text)
    return key.strip(), [parse_value(v.strip()) for v in raw.split(",")]


class DaskExecutor(Executor):
    """A ``concurrent.futures`` executor on a Dask distributed cluster (its client's own)."""

    def __init__(self, address: str) -> None:
        from distributed import Client

        self.client = Client(address, timeout="10s")
        self.inner = self.client.get_executor(pure=False)

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Future[Any]:
        return self.inner.submit(fn, *args, **kwargs)

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        self.inner.shutdown(wait=wait)
        self.client.close()


def executor_factory(spec: str) -> Callable[[int], Executor]:
    """``local`` (processes) or ``dask://HOST:PORT`` (a running Dask scheduler)."""
    if spec in ("", "local"):
        return local_executor
    if spec.startswith("dask://"):
        address = "tcp://" + spec[len("dask://"):]
        try:
            import distributed  # noqa: F401
        except ImportError as exc:
            raise ConfigError("--executor", "executor", "the Dask extra (pip install 'cotrack[dask]')",
                              str(exc)) from None
        return lambda _workers: DaskExecutor(address)
    raise ConfigError("--executor", "executor", "local or dask://HOST:PORT", spec)


class Progress:
    """A progress bar on stderr: rewritten in place on a terminal, every 10 % otherwise."""

    def __init__(self, total: int, stream: Any = None) -> None:
        self.total = total
        self.stream = stream or sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.next_mark = 0.1

    def __call__(self, done: int, total: int, failed: int) -> None:
        frac = done / max(total, 1)
        bar = "#" * int(30 * frac)
        line = f"study: [{bar:<30}] {done}/{total} runs, {failed} failed"
        if self.tty:
            print("\r" + line, end="" if done < total else "\n", file=self.stream, flush=True)
        elif frac + 1e-9 >= self.next_mark or done == total:
            print(line, file=self.stream, flush=True)
            while self.next_mark <= frac + 1e-9:
                self.next_mark += 0.1


def _num(x: Any) -> float:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return math.nan
    return v


def summary(rows: list[dict[str, Any]], max_reruns: int = 10) -> str:
    """The table: per grid point, pass rate, failure reasons, worst clearance and standoff."""
    groups: dict[str, list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault(r.get("params", "") or "(base)", []).append(r)
    head = f"{'parameters':<34}{'runs':>5}{'pass':>6}{'rate':>7}  " + "".join(f"{k[:9]:>10}" for k in REASONS)
    head += f"{'min clear m':>12}{'min stand m':>12}"
    lines = [head]
    for key, rs in groups.items():
        n = len(rs)
        ok = sum(bool(r.get("passed")) for r in rs)
        counts: Counter[str] = Counter()
        for r in rs:
            for reason in str(r.get("reasons", "")).split(";"):
                if reason:
                    counts[reason] += 1
        clear = min((_num(r.get("min_vehicle_distance_m")) for r in rs), default=math.nan, key=_nan_last)
        stand = min((_num(r.get("min_standoff_m")) for r in rs), default=math.nan, key=_nan_last)
        lines.append(f"{key[:33]:<34}{n:>5}{ok:>6}{100.0 * ok / max(n, 1):>6.1f}%  "
                     + "".join(f"{counts.get(k, 0):>10}" for k in REASONS) + f"{clear:>12.1f}{stand:>12.1f}")
    fails = [r for r in rows if not r.get("passed")]
    if fails:
        lines += ["", f"failed runs ({len(fails)}; re-run any with its command):"]
        for r in fails[:max_reruns]:
            lines.append(f"  [{r.get('reasons')}] {r.get('details', '')}")
            lines.append(f"      {r.get('rerun')}")
        if len(fails) > max_reruns:
            lines.append(f"  ... and {len(fails) - max_reruns} more in runs.csv")
    return "\n".join(lines)


def _nan_last(x: float) -> float:
    return x if math.isfinite(x) else math.inf


def write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(CSV_FIELDS), extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow(r)


def _main(argv: list[str]) -> int:
    p = parser("study", "Monte Carlo over seeds, parameter grids and random mission families.")
    p.add_argument("scenario", nargs="?", help="a scenario file or name (or use --family)")
    p.add_argument("--family", help="a mission family (random): every run a mission drawn from its seed")
    p.add_argument("--runs", type=int, default=20, help="seeds per grid point")
    p.add_argument("--seed0", type=int, default=1, help="first seed (seeds seed0 .. seed0 + runs - 1)")
    p.add_argument("--vary", action="append", default=[], metavar="KEY=V1,V2",
                   help="a grid over a dotted scenario key, e.g. vehicle.control.law=gradient,rhc (repeatable)")
    p.add_argument("--comms", choices=sorted(COMMS_LEVELS), default="fast", help="comms level (default fast)")
    p.add_argument("--fidelity", choices=sorted(FIDELITIES), default="bearing")
    p.add_argument("--executor", default="local", help="local (default) or dask://HOST:PORT")
    p.add_argument("--workers", type=int, default=1, help="local worker processes")
    p.add_argument("--out", type=Path, help="output directory (default runs/study-NAME)")
    p.add_argument("--keep-logs", action="store_true", help="keep the run directory of every failed run")
    p.add_argument("--no-plots", action="store_true")
    a = p.parse_args(argv)
    if bool(a.scenario) == bool(a.family):
        p.error("give a scenario or --family, not both")
    if a.runs < 1 or a.workers < 1:
        return config_error_exit(ConfigError("--runs/--workers", "", "positive counts", (a.runs, a.workers)))
    try:
        grid = [parse_vary(v) for v in a.vary]
        make = executor_factory(a.executor)
        name = f"family:{a.family}" if a.family else a.scenario
        from sim_backend.study import Task, build_scenario

        build_scenario(Task(0, a.seed0, name, tuple((k, vals[0]) for k, vals in grid)))  # fail fast on bad input
        for k, vals in grid:
            for v in vals:
                build_scenario(Task(0, a.seed0, name, ((k, v),)))
    except (ConfigError, ValueError) as exc:
        err = exc if isinstance(exc, ConfigError) else ConfigError(str(a.family), "family", "a known family", str(exc))
        return config_error_exit(err)
    out = a.out or Path("runs") / f"study-{(a.family or Path(a.scenario).stem)}"
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        print(f"cotrack: error: --out {out}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    keep = str(out / "failed") if a.keep_logs else ""
    tasks = make_tasks(name, range(a.seed0, a.seed0 + a.runs), grid, a.comms, a.fidelity, keep)
    rows = run_study(tasks, make, a.workers, Progress(len(tasks)))
    write_csv(out / "runs.csv", rows)
    text = summary(rows)
    (out / "summary.txt").write_text(text + "\n")
    print(text)
    figures: list[Path] = []
    if not a.no_plots:
        try:
            from sim_backend.study_plots import draw_study

            figures = draw_study(rows, out)
        except RuntimeError as exc:
            print(f"cotrack: figures skipped: {exc}", file=sys.stderr)
    print(f"wrote {out / 'runs.csv'}, {out / 'summary.txt'}" + "".join(f", {f}" for f in figures))
    return 0
