"""The mission state a restarted process resumes from (issue 10): the source estimate (both
mirror hypotheses), the team observer's copies, the mission phase, the navigation solution,
the failsafes' latches (an abort stays an abort) and the link's replay memory.

:func:`snapshot` turns a :class:`~vehicle.node.VehicleNode` into a JSON-able dict;
:func:`restore` puts one back into a freshly built node. The state file is replaced
atomically (:func:`save`: write, fsync, rename, fsync the directory), so a kill -9 or a power
cut leaves either the old or the new state, never a torn one; :func:`load` refuses a state of
another vehicle, of another mission (``mission_id``: a digest of the team, datum and mission
config) or one too old. A mission that was done resumes as done: a process restarted after
the end of its mission does not start it again.

Times in the state are mission seconds; ``mission_start_utc_s`` anchors them, so a resumed
process continues the mission clock at ``utc - mission_start_utc_s`` (``LoopClock(t0_s=...)``).
Component state is kept as plain attributes (numbers, strings, lists and dicts of them, numpy
arrays): an attribute the snapshot does not know in a newer build is simply left at its fresh
value, and one whose shape changed is not restored.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
from collections import Counter, deque
from pathlib import Path
from typing import Any

import numpy as np

from vehicle import topics as T
from vehicle.config.vehicle_config import VehicleConfig
from vehicle.estimation.model_selection import ModelSelectingTracker, Tracker
from vehicle.estimation.tracker import Hypothesis, MirrorTracker, StoredBearing
from vehicle.failsafe import Condition
from vehicle.navigation.ekf import NavEkf
from vehicle.navigation.navigator import Navigator
from vehicle.node import VehicleNode
from vehicle.observer import Copy

VERSION = 1
_SKIP = {"bus", "cfg", "datum", "noise", "source", "settings", "dyn", "hypotheses", "memory", "copies",
         "stop_action", "last_out", "abort", "hold_heading_rad", "ekf", "history", "active"}
_FAILSAFE_SKIP = frozenset({"start_s"})  # the failsafes' process start belongs to one process
# (a stop request and the process start belong to one process; the rest are restored explicitly)


def mission_id(cfg: VehicleConfig) -> str:
    """What makes two runs the same mission: the team, the datum and the mission section."""
    text = repr((sorted(cfg.team), cfg.datum_lat_deg, cfg.datum_lon_deg, cfg.mission))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


_NOT = object()  # a value that is not plain data


def _value(v: Any, depth: int = 0) -> Any:
    """``v`` as JSON data (numbers, strings, lists, string-keyed dicts; numpy arrays as lists), or ``_NOT``."""
    if v is None or isinstance(v, (bool, int, str)):
        return v
    if isinstance(v, float):
        return v if math.isfinite(v) else repr(v)  # inf, -inf, nan
    if depth > 4:
        return _NOT
    if isinstance(v, np.ndarray) and v.dtype.kind in "fiub":
        return _value(v.tolist(), depth + 1)
    if isinstance(v, np.generic):
        return _value(v.item(), depth)
    if isinstance(v, (list, tuple)):
        items = [_value(x, depth + 1) for x in v]
        return _NOT if any(x is _NOT for x in items) else items
    if isinstance(v, dict) and all(isinstance(k, str) for k in v):
        d = {k: _value(x, depth + 1) for k, x in v.items()}
        return _NOT if any(x is _NOT for x in d.values()) else d
    return _NOT


def _plain(obj: Any, skip: frozenset[str] = frozenset()) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in vars(obj).items():
        if k in _SKIP or k in skip or k.startswith("_") or callable(v):
            continue
        data = _value(v)
        if data is not _NOT:
            out[k] = data
    return out


def _restored(cur: Any, v: Any) -> Any:
    """``v`` (JSON data) shaped like the fresh value ``cur``, or ``_NOT`` if it does not fit."""
    if isinstance(v, str) and isinstance(cur, float) and v in ("inf", "-inf", "nan"):
        return float(v)
    if isinstance(cur, np.ndarray):
        arr = np.asarray(v, dtype=cur.dtype)
        return arr if arr.shape == cur.shape else _NOT
    if isinstance(cur, tuple) and isinstance(v, list):
        return tuple(v)
    if isinstance(cur, float) and isinstance(v, int) and not isinstance(v, bool):
        return float(v)
    if cur is None or v is None or isinstance(v, type(cur)):
        return v
    return _NOT


def _apply(obj: Any, state: dict[str, Any], skip: frozenset[str] = frozenset()) -> None:
    for k, v in state.items():
        if k in _SKIP or k in skip or not hasattr(obj, k):
            continue
        new = _restored(getattr(obj, k), v)
        if new is not _NOT:
            setattr(obj, k, new)


def _nav_state(nav: Navigator) -> dict[str, Any]:
    """The navigation filter's state and covariance, and the dead-reckoning history ranges are placed through."""
    ekf = {"x": nav.ekf.x.tolist(), "P": nav.ekf.P.tolist()} if nav.ekf is not None else None
    return {**_plain(nav), "ekf": ekf, "history": _value(nav.history.state())}


def _restore_nav(nav: Navigator, ns: dict[str, Any]) -> None:
    _apply(nav, ns)
    counters = ns.get("counters")
    if isinstance(counters, dict):
        nav.counters = Counter({str(k): int(v) for k, v in counters.items() if isinstance(v, int)})
    ekf = ns.get("ekf")
    if isinstance(ekf, dict):
        x, P = np.asarray(ekf.get("x", []), dtype=float), np.asarray(ekf.get("P", []), dtype=float)
        n = len(x)
        if n and P.shape == (n, n) and np.all(np.isfinite(x)) and np.all(np.isfinite(P)):
            nav.ekf = NavEkf(x, P)
    if isinstance(ns.get("history"), dict):
        nav.history.restore(ns["history"])


def _mirror_state(tr: MirrorTracker) -> dict[str, Any]:
    return {**_plain(tr), "hypotheses": [dataclasses.asdict(h) for h in tr.hypotheses],
            "memory": [dataclasses.astuple(b) for b in tr.memory]}


def _tracker_state(tr: Tracker) -> dict[str, Any]:
    """A mirror tracker's state; with ``source_model: auto``, each model's and the selection's."""
    if isinstance(tr, ModelSelectingTracker):
        return {**_plain(tr), "models": {name: _mirror_state(t) for name, t in tr.trackers.items()}}
    return _mirror_state(tr)


def _restore_mirror(tr: MirrorTracker, trs: dict[str, Any]) -> None:
    tr.hypotheses = [Hypothesis(int(h["side"]), list(h["x"]), [list(r) for r in h["P"]],
                                float(h["log_likelihood"]), int(h["updates"]), bool(h.get("velocity_free", False)))
                     for h in trs.get("hypotheses", []) if len(h["x"]) == tr.source.dim]
    tr.memory = deque((StoredBearing(*map(float, b)) for b in trs.get("memory", [])), maxlen=tr.memory.maxlen)
    _apply(tr, trs)


def _restore_tracker(tr: Tracker, trs: dict[str, Any]) -> None:
    """Only the state of the same model goes back: a saved 4-state (constant velocity) estimate
    does not fit a 2-state tracker, and a model changed in the config starts afresh."""
    if isinstance(tr, ModelSelectingTracker):
        if "models" not in trs:
            return
        for name, t in tr.trackers.items():
            _restore_mirror(t, trs.get("models", {}).get(name, {}))
        _apply(tr, {k: v for k, v in trs.items() if k != "models"})
        if tr.active_name not in tr.trackers:
            tr.active_name = "random_walk"
    elif "models" not in trs:
        _restore_mirror(tr, trs)


def snapshot(node: VehicleNode) -> dict[str, Any]:
    clock = node.bus.clock
    now, utc = clock.now_s(), clock.utc_s()
    tr, ob, fs = node.tracker, node.observer, node.failsafe
    auth = node.link.auth
    return {
        "version": VERSION, "vehicle_id": node.cfg.id, "mission_id": mission_id(node.cfg),
        "t_s": now, "utc_s": utc, "mission_start_utc_s": utc - now,
        "mission": {**_plain(node.mission), "nav_surfacing": _plain(node.mission.nav_surfacing)},
        "nav": _nav_state(node.nav),
        "tracker": _tracker_state(tr),
        "observer": {"copies": [{"vehicle_id": c.vehicle_id, "state": list(c.state), "t_s": c.t_s,
                                 "last_packet_t_s": c.last_packet_t_s, "controls": [list(x) for x in c.controls]}
                                for c in ob.copies.values()], **_plain(ob)},
        "node": {"teammate_tracking": {str(k): v for k, v in node.teammate_tracking.items()},
                 "fusion_events": node.fusion_events},
        "failsafe": {**_plain(fs, _FAILSAFE_SKIP), "abort": dataclasses.asdict(fs.abort) if fs.abort else None,
                     "active": {k: dataclasses.asdict(c) for k, c in fs.active.items()},
                     "last_out": _value(dataclasses.asdict(fs.last_out)) if fs.last_out else None},
        "auth": {str(k): v for k, v in auth.last_stamp.items()} if auth is not None else {},
    }


def restore(node: VehicleNode, state: dict[str, Any]) -> None:
    """Put ``state`` (from :func:`snapshot`) into ``node``, freshly built at ``state['t_s']`` or later."""
    _apply(node.mission, state.get("mission", {}))
    _apply(node.mission.nav_surfacing, state.get("mission", {}).get("nav_surfacing", {}))
    _restore_nav(node.nav, state.get("nav", {}))
    trs = state.get("tracker", {})
    _restore_tracker(node.tracker, trs)
    ob = node.observer
    obs = state.get("observer", {})
    _apply(ob, obs)
    for c in obs.get("copies", []):
        s = c["state"]
        ob.copies[int(c["vehicle_id"])] = Copy(int(c["vehicle_id"]), (s[0], s[1], s[2], s[3], s[4]), float(c["t_s"]),
                                               c["last_packet_t_s"],
                                               controls=deque(tuple(map(float, x)) for x in c["controls"]))  # type: ignore[misc]
    ns = state.get("node", {})
    node.teammate_tracking = {int(k): bool(v) for k, v in ns.get("teammate_tracking", {}).items()}
    node.fusion_events = int(ns.get("fusion_events", 0))
    fss = state.get("failsafe", {})
    _apply(node.failsafe, fss, _FAILSAFE_SKIP)
    node.failsafe.active = {str(k): Condition(**c) for k, c in fss.get("active", {}).items()}
    if fss.get("abort"):
        node.failsafe.abort = T.AbortRequest(**fss["abort"])
    if fss.get("last_out"):  # the rate limits go on from the last command
        last: dict[str, Any] = {k: float(v) if v in ("nan", "inf", "-inf") else v
                                for k, v in fss["last_out"].items()}
        node.failsafe.last_out = T.Command(**last)
    if node.link.auth is not None:
        node.link.auth.last_stamp.update({int(k): int(v) for k, v in state.get("auth", {}).items()})


def save(path: Path, state: dict[str, Any]) -> None:
    """Replace ``path`` atomically with ``state`` (JSON)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    data = json.dumps(state, separators=(",", ":"), allow_nan=False).encode()
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o640)
    try:
        os.write(fd, data)
        os.fsync(fd)
    finally:
        os.close(fd)
    os.replace(tmp, path)
    dfd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(dfd)
    finally:
        os.close(dfd)


def load(path: Path, cfg: VehicleConfig, utc_now_s: float, max_age_s: float) -> tuple[dict[str, Any] | None, str]:
    """(state, why): the state to resume, or ``None`` and the reason it is not resumed."""
    try:
        state = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return None, "no persisted state"
    except (OSError, ValueError) as exc:
        return None, f"unreadable state file {path}: {exc}"
    if not isinstance(state, dict) or state.get("version") != VERSION:
        return None, f"{path}: not a version-{VERSION} state file"
    if state.get("vehicle_id") != cfg.id:
        return None, f"{path}: state of vehicle {state.get('vehicle_id')}, not {cfg.id}"
    if state.get("mission_id") != mission_id(cfg):
        return None, f"{path}: state of another mission (team, datum or mission config changed)"
    age = utc_now_s - float(state.get("utc_s", 0.0))
    if not -60.0 <= age <= max_age_s:
        return None, f"{path}: state {age:.0f} s old (resume_max_age_s {max_age_s:g})"
    return state, f"resumed from {path} ({age:.0f} s old, phase {state['mission'].get('phase')})"


def resume(node: VehicleNode, state: dict[str, Any], note: str = "resumed") -> None:
    """:func:`restore`, then say so on the bus: the mission phase (reason ``resumed``) and an event."""
    restore(node, state)
    now = node.bus.clock.now_s()
    node.bus.publish(T.MISSION, T.MissionState(now, node.mission.phase, "resumed"))
    node.bus.publish(T.EVENT, T.ServiceEvent(now, "info", "persist", note))
