"""The composition root (design.md, The vehicle process): from one validated vehicle
config and a ``Hal``, build the drivers from their device URIs and the vehicle node, and
register them all on the scheduler. Nothing else builds hardware.

Drivers are looked up by device kind in ``DRIVERS`` and imported only when a URI for
them is configured; each driver module provides ``create(cfg, hal, bus) -> DriverBase``.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, fields
from typing import Any

from hal.hal import Hal
from vehicle.bus import Bus
from vehicle.config.schema import ConfigError
from vehicle.config.vehicle_config import VehicleConfig
from vehicle.node import VehicleNode
from vehicle.scheduler import Scheduler

DRIVERS: dict[str, str] = {
    "modem": "drivers.micromodem.driver",
    "array": "drivers.hydrophone_array.driver",
}


@dataclass
class Vehicle:
    cfg: VehicleConfig
    node: VehicleNode
    drivers: dict[str, Any]


def build_vehicle(cfg: VehicleConfig, hal: Hal, bus: Bus, scheduler: Scheduler, source: str = "config") -> Vehicle:
    drivers: dict[str, Any] = {}
    for f in fields(cfg.devices):
        uri = getattr(cfg.devices, f.name)
        if not uri or f.name not in DRIVERS:
            continue
        try:
            module = importlib.import_module(DRIVERS[f.name])
        except ImportError as exc:
            raise ConfigError(source, f"devices.{f.name}", "a device kind this build has a driver for", uri) from exc
        driver = module.create(cfg, hal, bus)
        scheduler.every(driver.poll_period_s, driver.poll, f"driver.{f.name}")
        drivers[f.name] = driver
    node = VehicleNode(cfg, bus, scheduler)
    return Vehicle(cfg, node, drivers)
