"""ArduSub's flight modes by name (``custom_mode`` numbers, peers.md §3.4), without pymavlink: the
driver's config validates its ``mode`` against them when any vehicle config loads, and a config
must not pull the MAVLink dialect in (``cotrack`` start-up)."""

from __future__ import annotations

SUB_MODES: dict[str, int] = {"STABILIZE": 0, "ACRO": 1, "ALT_HOLD": 2, "AUTO": 3, "GUIDED": 4, "CIRCLE": 7,
                             "SURFACE": 9, "POSHOLD": 16, "MANUAL": 19, "MOTOR_DETECT": 20, "SURFTRAK": 21}
MODE_NAMES: dict[int, str] = {v: k for k, v in SUB_MODES.items()}
