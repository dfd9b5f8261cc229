"""The composition root (design.md, The vehicle process): from one validated vehicle
config and a ``Hal``, build the drivers from their device URIs and the vehicle node (an AUV's
``VehicleNode``, or a ``TopsideNode`` for ``role: topside``), and register them all on the
scheduler. Nothing else builds hardware.

Drivers are found in the ``cotrack.drivers`` registry (``vehicle/config/sections.py``):
for every registered kind whose ``devices.<kind>`` URI is set, the driver's module is
imported (only then) and its ``create(cfg, hal, bus) -> DriverBase`` called, and its ``poll``
registered as a scheduler poll woken by its links' input, its ``WAKE_TOPICS`` and its own
``next_poll_s`` (``vehicle/scheduler.py``). This is the one
module that knows both the drivers and the vehicle logic; they meet only on bus topics.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, fields
from typing import Any

from hal.hal import Hal
from vehicle.bus import Bus
from vehicle.config.schema import ConfigError
from vehicle.config.sections import specs
from vehicle.config.vehicle_config import VehicleConfig
from vehicle.node import VehicleNode
from vehicle.scheduler import Scheduler
from vehicle.topside import TopsideNode


@dataclass
class Vehicle:
    cfg: VehicleConfig
    node: VehicleNode | TopsideNode
    drivers: dict[str, Any]


def build_vehicle(cfg: VehicleConfig, hal: Hal, bus: Bus, scheduler: Scheduler, source: str = "config") -> Vehicle:
    drivers: dict[str, Any] = {}
    registry = specs()
    for f in fields(cfg.devices):
        uri = getattr(cfg.devices, f.name)
        spec = registry.get(f.name)
        if not uri or spec is None:
            continue  # a secondary URI (e.g. array_control) is its driver's business
        try:
            module = importlib.import_module(spec.driver)
        except ImportError as exc:
            raise ConfigError(source, f"devices.{f.name}", "a device kind this build has a driver for", uri) from exc
        driver = module.create(cfg, hal, bus)
        # polled at its ticks when woken by input or its own timers (drivers/base.py, vehicle/scheduler.py);
        # safe_poll: no exception of any type escapes a driver's poll
        task = scheduler.poll(driver.poll_period_s, getattr(driver, "safe_poll", driver.poll), f"driver.{f.name}",
                              due=getattr(driver, "next_poll_s", None))
        driver.on_input = task.wake
        for topic in getattr(driver, "WAKE_TOPICS", ()):
            bus.wake_on(topic, task.wake)
        drivers[f.name] = driver
    node: VehicleNode | TopsideNode = TopsideNode(cfg, bus, scheduler) if cfg.role == "topside" \
        else VehicleNode(cfg, bus, scheduler)
    return Vehicle(cfg, node, drivers)
