"""``cotrack benchmark estimator``, cost: one GEKF predict + update (vehicle code) against a
plain-float EKF of the same state written inline here, measured in the same run (issue 11:
GEKF <= 5 us and <= 3.5x the plain-float EKF, 2 states).

* 2 states: ``RandomWalkSource.predict`` + ``gekf.update`` (robust, measured SNR, informed
  prior, so the update takes its full path) against an inline random-walk EKF with the same
  chi-square gate;
* 4 states: ``ConstantVelocitySource.predict`` + ``gekf.update`` against an inline
  constant-velocity EKF (F P F^T + Q written out, the same gate).

Timing: CPU time of the process (``HostStopwatch.process_cpu_s``) and wall time, per batch
of ``calls`` calls; the candidates run interleaved, batch after batch, ``repeats`` times, and
each keeps its best batch, so that other load on a shared machine counts least and every
ratio compares batches run side by side.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from hal.linux.clock import HostStopwatch
from vehicle.config.vehicle_config import ArrayConfig
from vehicle.estimation.bearing_model import NoiseModel, geometry
from vehicle.estimation.gekf import CHI2_1_999, GekfSettings, update
from vehicle.estimation.source_model import ConstantVelocitySource, RandomWalkSource
from vehicle.geometry import wrap_pi

HALF_PI = 0.5 * math.pi
TARGET_US = 5.0
TARGET_RATIO = 3.5


def _bearing_terms(x_n: float, x_e: float, q_n: float, q_e: float, psi: float, g: float, sigma0: float,
                   kappa: float, eps: float, z: float) -> tuple[float, float, float, float]:
    """(a_n, a_e, sigma, zeta) of the ambiguous bearing, plain floats."""
    d_n = x_n - q_n
    d_e = x_e - q_e
    r2 = d_n * d_n + d_e * d_e
    gamma = wrap_pi(math.atan2(d_e, d_n) - psi)
    s = 1.0 if gamma >= 0.0 else -1.0
    h = abs(gamma) - HALF_PI
    c = math.cos(h)
    return -s * d_e / r2, s * d_n / r2, sigma0 + kappa * g / (c * c + eps), wrap_pi(z - h)


def ekf2_inline(x_n: float, x_e: float, p11: float, p12: float, p22: float, z: float, q_n: float,
                q_e: float, psi: float, g: float, sigma0: float, kappa: float, eps: float,
                q: float) -> tuple[float, float, float, float, float]:
    """Plain-float 2-state EKF: random-walk predict, one ambiguous bearing, chi-square gate."""
    p11 += q
    p22 += q
    d_n = x_n - q_n
    d_e = x_e - q_e
    r2 = d_n * d_n + d_e * d_e
    gamma = wrap_pi(math.atan2(d_e, d_n) - psi)
    s = 1.0 if gamma >= 0.0 else -1.0
    h = abs(gamma) - HALF_PI
    a_n = -s * d_e / r2
    a_e = s * d_n / r2
    c = math.cos(h)
    sigma = sigma0 + kappa * g / (c * c + eps)
    zeta = wrap_pi(z - h)
    pa_n = p11 * a_n + p12 * a_e
    pa_e = p12 * a_n + p22 * a_e
    S = a_n * pa_n + a_e * pa_e + sigma
    if zeta * zeta / S > CHI2_1_999:  # the same innovation gate as the GEKF
        return x_n, x_e, p11, p12, p22
    k_n = pa_n / S
    k_e = pa_e / S
    return (x_n + k_n * zeta, x_e + k_e * zeta, p11 - k_n * pa_n, p12 - k_n * pa_e, p22 - k_e * pa_e)


def ekf4_inline(x: tuple[float, float, float, float], P: tuple[float, ...], z: float, q_n: float, q_e: float,
                psi: float, g: float, sigma0: float, kappa: float, eps: float, q: float, T: float
                ) -> tuple[tuple[float, float, float, float], tuple[float, ...]]:
    """Plain-float 4-state EKF: constant-velocity predict (upper triangle of P, row-major:
    00 01 02 03 11 12 13 22 23 33), one ambiguous bearing, chi-square gate."""
    p00, p01, p02, p03, p11, p12, p13, p22, p23, p33 = P
    # F P F^T + Q with F = [[I, T I], [0, I]], Q = q [[T^3/3 I, T^2/2 I], [T^2/2 I, T I]]
    q1, q2, q3 = q * T * T * T / 3.0, q * T * T / 2.0, q * T
    n00 = p00 + 2.0 * T * p02 + T * T * p22 + q1
    n01 = p01 + T * (p03 + p12) + T * T * p23
    n02 = p02 + T * p22 + q2
    n03 = p03 + T * p23
    n11 = p11 + 2.0 * T * p13 + T * T * p33 + q1
    n12 = p12 + T * p23
    n13 = p13 + T * p33 + q2
    n22 = p22 + q3
    n23 = p23
    n33 = p33 + q3
    x0, x1, v0, v1 = x[0] + T * x[2], x[1] + T * x[3], x[2], x[3]
    a0, a1, sigma, zeta = _bearing_terms(x0, x1, q_n, q_e, psi, g, sigma0, kappa, eps, z)
    b0 = n00 * a0 + n01 * a1
    b1 = n01 * a0 + n11 * a1
    b2 = n02 * a0 + n12 * a1
    b3 = n03 * a0 + n13 * a1
    S = a0 * b0 + a1 * b1 + sigma
    if zeta * zeta / S > CHI2_1_999:
        return (x0, x1, v0, v1), (n00, n01, n02, n03, n11, n12, n13, n22, n23, n33)
    k = zeta / S
    iS = 1.0 / S
    return ((x0 + b0 * k, x1 + b1 * k, v0 + b2 * k, v1 + b3 * k),
            (n00 - b0 * b0 * iS, n01 - b0 * b1 * iS, n02 - b0 * b2 * iS, n03 - b0 * b3 * iS,
             n11 - b1 * b1 * iS, n12 - b1 * b2 * iS, n13 - b1 * b3 * iS, n22 - b2 * b2 * iS,
             n23 - b2 * b3 * iS, n33 - b3 * b3 * iS))


def _case(model: NoiseModel) -> tuple[float, float, float, float, float]:
    """An informed prior near a source 144 m abeam: (q_n, q_e, psi, g, z)."""
    q_n, q_e, psi = 0.0, 100.0, HALF_PI
    geo = geometry(144.0, 100.0, q_n, q_e, psi, True)
    return q_n, q_e, psi, model.inverse_snr(geo.r)[0], geo.h + 0.01


def candidates(model: NoiseModel) -> dict[str, Callable[[int], None]]:
    """name -> a function that makes ``n`` predict + update calls."""
    q_n, q_e, psi, g, z = _case(model)
    rw, cv = RandomWalkSource(0.02), ConstantVelocitySource(2e-4)
    x2, P2 = [145.0, 99.0], [[4.0, 0.5], [0.5, 3.0]]
    x4 = [145.0, 99.0, 0.1, -0.05]
    P4 = [[4.0, 0.5, 0.3, 0.0], [0.5, 3.0, 0.0, 0.2], [0.3, 0.0, 0.05, 0.0], [0.0, 0.2, 0.0, 0.04]]
    s0, ka, ep = model.sigma0_rad2, model.kappa_rad2, model.eps
    P4t = (4.0, 0.5, 0.3, 0.0, 3.0, 0.0, 0.2, 0.05, 0.0, 0.04)

    def gekf(src: RandomWalkSource | ConstantVelocitySource, x: list[float], P: list[list[float]],
             st: GekfSettings) -> Callable[[int], None]:
        def f(n: int) -> None:
            for _ in range(n):
                xp, Pp = src.predict(x, P, 1.0)
                update(xp, Pp, z, q_n, q_e, psi, model, st, g)
        return f

    def ekf2(n: int) -> None:
        for _ in range(n):
            ekf2_inline(x2[0], x2[1], P2[0][0], P2[0][1], P2[1][1], z, q_n, q_e, psi, g, s0, ka, ep, 0.02)

    def ekf4(n: int) -> None:
        xt = (x4[0], x4[1], x4[2], x4[3])
        for _ in range(n):
            ekf4_inline(xt, P4t, z, q_n, q_e, psi, g, s0, ka, ep, 2e-4, 1.0)

    return {
        "GEKF 2-state, b = 0 (vehicle code)": gekf(rw, x2, P2, GekfSettings(angular_info=False)),
        "GEKF 2-state, b kept": gekf(rw, x2, P2, GekfSettings(angular_info=True)),
        "plain-float 2-state EKF (inline)": ekf2,
        "GEKF 4-state CV, b = 0": gekf(cv, x4, P4, GekfSettings(angular_info=False)),
        "GEKF 4-state CV, b kept": gekf(cv, x4, P4, GekfSettings(angular_info=True)),
        "plain-float 4-state CV EKF (inline)": ekf4,
    }


def measure(calls: int = 20000, repeats: int = 7) -> dict[str, tuple[float, float]]:
    """name -> (best CPU us per call, best wall us per call), interleaved repeats."""
    fns = candidates(ArrayConfig(snr_ref_db=0.0).noise_model())
    best = {k: (math.inf, math.inf) for k in fns}
    n = max(1, calls)
    watch = HostStopwatch()
    for _ in range(max(1, repeats)):
        for name, fn in fns.items():
            cpu0 = watch.process_cpu_s()
            watch.restart()
            fn(n)
            wall = watch.elapsed_s()
            cpu = watch.process_cpu_s() - cpu0
            b = best[name]
            best[name] = (min(b[0], 1e6 * cpu / n), min(b[1], 1e6 * wall / n))
    return best


def table(calls: int = 20000, repeats: int = 7) -> str:
    res = measure(calls, repeats)
    ekf = {2: res["plain-float 2-state EKF (inline)"][0], 4: res["plain-float 4-state CV EKF (inline)"][0]}
    lines = [f"cost per predict + update: best of {repeats} interleaved batches of {calls} calls "
             "(CPU time; wall time alongside)",
             f"{'filter':<40}{'CPU us':>8}{'wall us':>9}{'x EKF':>7}"]
    for name, (cpu, wall) in res.items():
        ref = ekf[4 if "4-state" in name else 2]
        lines.append(f"{name:<40}{cpu:>8.2f}{wall:>9.2f}{cpu / ref:>7.2f}")
    g2 = res["GEKF 2-state, b = 0 (vehicle code)"][0]
    ok = g2 <= TARGET_US and g2 / ekf[2] <= TARGET_RATIO
    lines.append(f"target (issue 11): GEKF 2-state <= {TARGET_US:.0f} us and <= {TARGET_RATIO} x the plain-float "
                 f"EKF: {g2:.2f} us, {g2 / ekf[2]:.2f} x: {'met' if ok else 'NOT met'}")
    return "\n".join(lines)
