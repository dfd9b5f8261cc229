"""The simulated world need not agree with the vehicles' assumptions (issue 7 item 15): true
sound speed apart from the assumed one (at the arrays, at both fidelities, and in the
channel), a fixed per-vehicle array bias, AR(1) bearing noise with a stated correlation time.
Each checked against the closed form it should follow."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from drivers.hydrophone_array.config import ArrayDriverConfig
from drivers.hydrophone_array.protocol import decode_datagram
from drivers.hydrophone_array.reassembly import Reassembler
from hal.rng import RngFactory
from sim_backend.clock import SimClock
from sim_backend.devices.hydrophone_array.emulator import ArrayEmulator, Truth
from sim_backend.devices.hydrophone_array.sim_setup import emulator_config
from sim_backend.scenario import AcousticsSpec, Scenario, VehicleSpec, load_scenario
from sim_backend.world.world import World
from vehicle import topics as T
from vehicle.acoustics.pipeline import BearingPipeline
from vehicle.bus import Bus
from vehicle.config.vehicle_config import ArrayConfig
from vehicle.estimation.bearing_model import geometry

H_TRUE = math.radians(60.0)  # starboard, toward the stern
R_M = 40.0


def _world(acoustics: AcousticsSpec, bias_rad: float | None = 0.0) -> tuple[SimClock, World, Bus]:
    gamma = H_TRUE + 0.5 * math.pi
    sc = Scenario(vehicles=[VehicleSpec(1, 0.0, 0.0, 0.0, bias_rad)], acoustics=acoustics,
                  source=replace(Scenario().source, north_m=R_M * math.cos(gamma), east_m=R_M * math.sin(gamma)))
    clock = SimClock(1.2e9)
    bus = Bus("v1", clock)
    world = World(sc, Bus("world", clock), {1: bus}, RngFactory(3))
    return clock, world, bus


def _bearings(clock: SimClock, world: World, bus: Bus, n: int) -> np.ndarray:
    out = []
    for k in range(n):
        clock.set(float(k + 1))
        world.bearings()
        out += [b.h_rad for b in bus.drain(T.BEARING)]
    return np.array(out)


def test_the_vehicles_keep_their_own_sound_speed() -> None:
    sc = load_scenario("claytor-lake")
    assert sc.comms.sound_speed_mps == 1460.0 and sc.acoustics.sound_speed_mps == 1460.0
    for spec in sc.vehicles:
        cfg = sc.vehicle_config(spec)
        assert cfg.comms.sound_speed_mps == 1480.0 and cfg.array.sound_speed_mps == 1480.0
    assert [v.array_bias_rad for v in sc.vehicles] == pytest.approx([math.radians(0.8), math.radians(-0.6)])
    assert sc.acoustics.noise_correlation_s == 3.0 and sc.vehicle.array.snr_ref_db != sc.acoustics.snr_ref_db


@pytest.mark.parametrize("c_true", [1460.0, 1480.0, 1500.0])
def test_a_sound_speed_mismatch_scales_sin_h_at_bearing_fidelity(c_true: float) -> None:
    clock, world, bus = _world(AcousticsSpec(sound_speed_mps=c_true, snr_ref_db=20.0, bias_std_rad=0.0))
    z = _bearings(clock, world, bus, 400)
    expected = math.asin(1480.0 / c_true * math.sin(H_TRUE))  # 61.4 deg at 1460 m/s
    sigma = math.sqrt(world.true_noise.sigma0_rad2 + 1e-6)
    assert abs(z.mean() - expected) < 4.0 * sigma / math.sqrt(len(z))


def test_a_fixed_bias_is_used_and_a_missing_one_is_drawn() -> None:
    _, world, _ = _world(AcousticsSpec(bias_std_rad=0.01), bias_rad=math.radians(0.8))
    assert world.bodies[0].bias_rad == math.radians(0.8)
    _, world, _ = _world(AcousticsSpec(bias_std_rad=0.01), bias_rad=None)
    b = world.bodies[0].bias_rad
    assert b != 0.0 and abs(b) < 0.05  # drawn N(0, 0.01 rad)
    clock, world, bus = _world(AcousticsSpec(snr_ref_db=20.0, bias_std_rad=0.0), bias_rad=math.radians(1.0))
    z = _bearings(clock, world, bus, 400)
    assert z.mean() == pytest.approx(H_TRUE + math.radians(1.0), abs=math.radians(0.1))


@pytest.mark.parametrize("tau_s", [0.0, 3.0, 10.0])
def test_ar1_bearing_noise_has_the_stated_correlation_time(tau_s: float) -> None:
    """Bearings at 1 Hz: lag-k autocorrelation exp(-k / tau) (0 for white noise); the marginal
    variance is sigma either way."""
    clock, world, bus = _world(AcousticsSpec(noise_correlation_s=tau_s, bias_std_rad=0.0))
    z = _bearings(clock, world, bus, 6000)
    e = z - z.mean()
    for lag in (1, 3):
        rho = float(e[lag:] @ e[:-lag] / (e @ e))
        want = math.exp(-lag / tau_s) if tau_s > 0 else 0.0
        assert rho == pytest.approx(want, abs=0.05 if tau_s < 5 else 0.08)
    geo = geometry(world.source.n, world.source.e, 0.0, 0.0, 0.0)
    g = world.true_noise.inverse_snr(geo.r)[0]
    sigma = world.true_noise.sigma0_rad2 + world.true_noise.kappa_rad2 * g / (math.cos(geo.h) ** 2 + 0.03)
    assert e.var() == pytest.approx(sigma, rel=0.15 if tau_s < 5 else 0.3)


def test_a_sound_speed_mismatch_at_signal_fidelity_matches_the_bearing_level_law() -> None:
    """The TWA1 emulator in 1460 m/s water, the driver's beamformer steering for 1480 m/s:
    the measured bearing is asin(1480/1460 sin h), as World.bearings models it."""
    a = ArrayConfig()
    cfg = replace(emulator_config(a, 0.0, 1460.0), tow_length_m=0.0)
    assert cfg.geometry.sound_speed_mps == 1460.0

    class Link:
        def __init__(self) -> None:
            self.sent: list[bytes] = []

        def send(self, data: bytes, addr: tuple[str, int]) -> None:
            self.sent.append(data)

    clock = SimClock(1.7e9)
    link = Link()
    emu = ArrayEmulator(cfg, link, clock, np.random.default_rng(5), lambda r: 25.0,  # type: ignore[arg-type]
                        dest=("host", 5601), streaming=True)
    drv = ArrayDriverConfig()
    reasm, pipe = Reassembler(block_samples=drv.block_samples), BearingPipeline(drv.pipeline(a))
    gamma = H_TRUE + 0.5 * math.pi
    hs = []
    for k in range(1, 4 * 12 + 1):
        t = 0.25 * k
        clock.set(t)
        emu.observe(Truth(t, 0.0, 0.0, 0.0, 500.0 * math.cos(gamma), 500.0 * math.sin(gamma)))
        emu.step(t)
        for raw in link.sent:
            for b in reasm.feed(decode_datagram(raw)):
                res = pipe.process(b.iq, b.rate_hz, b.lo_hz, t)
                if res is not None:
                    hs.append(res.h_rad)
        link.sent.clear()
    assert len(hs) >= 8
    expected = math.asin(1480.0 / 1460.0 * math.sin(H_TRUE))
    assert float(np.mean(hs)) == pytest.approx(expected, abs=math.radians(0.15))
    assert abs(expected - H_TRUE) > math.radians(1.0)  # the effect is larger than the tolerance
