"""Every topic the metrics read is one the live accumulator keeps (sim_backend/metrics.py): the
topics ``metrics_of`` compares ``rec.topic`` with, found in its source, are all in METRIC_TOPICS
(``nav_metrics.nav_metrics_of``'s in NAV_TOPICS)."""

from __future__ import annotations

import ast
import inspect

from sim_backend import metrics, nav_metrics


def _compared_topics(fn: object) -> set[str]:
    tree = ast.parse(inspect.getsource(fn))  # type: ignore[arg-type]
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Compare) and isinstance(node.left, ast.Attribute) and node.left.attr == "topic":
            for cmp in node.comparators:
                if isinstance(cmp, ast.Constant) and isinstance(cmp.value, str):
                    found.add(cmp.value)
                elif isinstance(cmp, (ast.Tuple, ast.Set, ast.List)):
                    found |= {e.value for e in cmp.elts if isinstance(e, ast.Constant) and isinstance(e.value, str)}
    return found


def test_every_topic_the_metrics_read_is_kept_live() -> None:
    read = _compared_topics(metrics.metrics_of)
    assert {"vehicle_truth", "source_estimate", "modem_tx"} <= read  # the scan finds them
    assert read <= metrics.METRIC_TOPICS, sorted(read - metrics.METRIC_TOPICS)


def test_every_topic_the_navigation_metrics_read_is_kept_live() -> None:
    read = _compared_topics(nav_metrics.nav_metrics_of)
    assert {"vehicle_truth", "nav", "health", "mission"} <= read
    assert read <= nav_metrics.NAV_TOPICS, sorted(read - nav_metrics.NAV_TOPICS)
