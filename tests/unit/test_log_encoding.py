"""The run log's encoder (vehicle/log.py): orjson's bytes, the standard library's where orjson
would lose a NaN or an infinity (it writes null) or cannot encode a value; the taps see what the
log holds."""

from __future__ import annotations

import io
import json
import math
from typing import Any

import numpy as np

from vehicle import topics as T
from vehicle.log import LogWriter, Record, read_log


def _lines(log: LogWriter, buf: io.StringIO) -> list[Any]:
    log.flush()
    return [json.loads(line) for line in buf.getvalue().splitlines() if not line.startswith('["#topic"')]


def test_none_nan_infinity_and_the_text_null() -> None:
    buf = io.StringIO()
    log = LogWriter(stream=buf)
    log.write(1.0, "v1", T.COMPASS, T.CompassReading(1.0, 0.5))  # two None: orjson's line is kept
    log.write(2.0, "v1", T.COMPASS, T.CompassReading(2.0, math.nan, None, -math.inf, "null"))
    log.write(3.0, "v1", T.SOURCE_ESTIMATE, T.SourceEstimate(3.0, 1.0, 2.0, (1.0, math.nan), (1.0, 0.0, 0.0, 1.0),
                                                            1, 1, 3, 0))
    rows = _lines(log, buf)
    assert rows[0] == [1.0, "v1", "compass", 1.0, 0.5, None, None, ""]
    assert rows[1] == [2.0, "v1", "compass", 2.0, "nan", None, "-inf", "null"]
    assert rows[2][6] == [1.0, "nan"]
    assert log.bad_values == 2


def test_numpy_scalars_and_big_integers_are_logged_as_numbers() -> None:
    buf = io.StringIO()
    log = LogWriter(stream=buf)
    log.write(1.0, "world", T.SOURCE_TRUTH, T.SourceTruth(np.float64(1.5), np.float64(2.0), 3.0, 0.0, 0.0))
    log.write(2.0, "v1", T.FUSION, T.FusionEvent(2.0, (2**70,), (), 0.5, 0))
    rows = _lines(log, buf)
    assert rows[0][3:5] == [1.5, 2.0]
    assert rows[1][4] == [2**70]


def test_floats_survive_the_round_trip_exactly(tmp_path: Any) -> None:
    path = tmp_path / "log.jsonl"
    log = LogWriter(path)
    values = [1e-05, 1.5e-7, 0.1, 1216130400.05, 5e-324, 1.7976931348623157e308, -0.0, 123456.789e10]
    for i, v in enumerate(values):
        log.write(float(i), "world", T.SOURCE_TRUTH, T.SourceTruth(v, -v, v * 0.5, 0.0, 0.0))
    log.close()
    recs = list(read_log(path))
    assert [(r.data["t_s"], r.data["north_m"], r.data["east_m"], r.data["velocity_north_mps"]) for r in recs] == \
        [(v, -v, v * 0.5, 0.0) for v in values]


def test_a_tap_sees_the_records_of_its_topics_as_logged() -> None:
    log = LogWriter(stream=io.StringIO())
    seen: list[Record] = []
    log.tap({"compass"}, lambda t, node, topic, names, values: seen.append(Record(t, node, topic,
                                                                                dict(zip(names, values)))))
    log.write(1.0, "v1", T.COMPASS, T.CompassReading(1.0, math.inf))
    log.write(1.0, "world", T.SOURCE_TRUTH, T.SourceTruth(1.0, 1.0, 1.0, 0.0, 0.0))
    assert [r.topic for r in seen] == ["compass"]
    assert seen[0].data["heading_rad"] == "inf"  # what the log holds
