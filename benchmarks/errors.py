"""Error-model benchmark: Phi and Qd of the 15-state model over 1 s intervals.

Run: python benchmarks/errors.py
Prints the cost of one ``transition_over`` call over a 1 s interval cut into
200 sub-steps (200 Hz IMU intervals), of a typical filter epoch of 10
sub-steps, of one exact Van Loan discretisation, and of the batched version
(many 1 s intervals in one call; and one hour of 10-sub-step filter epochs in
one call). Each figure is the best of several repetitions, timed in CPU
seconds of the process (``time.process_time``) and in wall seconds
(``time.perf_counter``); the printed times are CPU time. The last lines are
``discretise_intervals_per_s=<number>`` (1 s intervals of 200 sub-steps each
per wall second, batched) and ``discretise_intervals_per_cpu_s=<number>`` (per
CPU second).
"""

from __future__ import annotations

import os
import time

import numpy as np

from insgnss import errors, strapdown
from insgnss.imu import TACTICAL
from insgnss.strapdown import NavState

WALL: dict[str, float] = {}


def best_time(fn, repeat: int = 7, number: int = 1, name: str = "") -> float:
    """Best CPU seconds per call over ``repeat`` rounds of ``number`` calls (the best
    wall seconds go to ``WALL[name]``)."""
    best = best_wall = np.inf
    for _ in range(repeat):
        w0, c0 = time.perf_counter(), time.process_time()
        for _ in range(number):
            fn()
        best = min(best, (time.process_time() - c0) / number)
        best_wall = min(best_wall, (time.perf_counter() - w0) / number)
    WALL[name] = best_wall
    return best


def trajectory(seconds: float, rate_hz: float):
    """A dynamic strapdown trajectory: states (n+1), specific force and dt (n)."""
    n = int(seconds * rate_hz)
    dt = 1.0 / rate_hz
    t = dt * np.arange(1, n + 1)
    w = 0.05 * np.stack([np.sin(0.3 * t), np.cos(0.2 * t), np.sin(0.05 * t)], axis=1)
    f = np.stack([0.5 * np.sin(0.1 * t), 0.3 * np.cos(0.07 * t), -9.80 + 0 * t], axis=1)
    s0 = NavState.from_geodetic(0.0, np.radians(48.78), np.radians(9.18), 300.0,
                                v_n=[10.0, 0.0, 0.0])
    nav = strapdown.integrate(s0, t, w * dt, f * dt)
    return nav, f, np.full(n, dt)


def main(epochs: int = 50, rate_hz: float = 200.0) -> dict[str, float]:
    m = int(rate_hz)  # sub-steps per 1 s interval
    nav, f_p, dt = trajectory(epochs, rate_hz)
    layout, imu = errors.NAV15, TACTICAL

    one = best_time(lambda: errors.transition_over(layout, nav.r_e[: m + 1], nav.C_pe[: m + 1],
                                                   f_p[:m], dt[:m], imu), number=5)
    k = m // 10  # a filter epoch of 10 sub-steps of 0.1 s (mean force of each)
    f10 = f_p[:m].reshape(10, k, 3).mean(axis=1)
    epoch10 = best_time(lambda: errors.transition_over(
        layout, nav.r_e[: m + 1 : k], nav.C_pe[: m + 1 : k], f10, 0.1, imu), number=50)
    F = errors.F_matrix(layout, nav.r_e[m // 2], nav.C_pe[m // 2], f_p[m // 2], imu)
    G, Qc = errors.noise_input(layout, nav.C_pe[m // 2], imu)
    van_loan = best_time(lambda: errors.discretize(F, G, Qc, 1.0), number=20)

    # batched: `epochs` intervals of 1 s, each of m sub-steps, in one call
    idx = np.arange(epochs)[:, None] * m + np.arange(m + 1)[None, :]
    r_b, C_b = nav.r_e[idx], nav.C_pe[idx]
    f_b, dt_b = f_p.reshape(epochs, m, 3), dt.reshape(epochs, m)
    batch = best_time(lambda: errors.transition_over(layout, r_b, C_b, f_b, dt_b, imu), repeat=3,
                      name="batch")
    rate = epochs / batch

    # batched filter epochs: 3600 epochs of 10 sub-steps of 0.1 s in one call (1 h);
    # the 36001 states of a 180 s, 200 Hz run stand in for them (the cost does not
    # depend on the values, and a free-inertial hour would leave the Earth vertically)
    nav_h, f_h, _ = trajectory(180.0, 200.0)
    e_idx = np.arange(3600)[:, None] * 10 + np.arange(11)[None, :]
    hour = best_time(lambda: errors.transition_over(
        layout, nav_h.r_e[e_idx], nav_h.C_pe[e_idx], f_h.reshape(3600, 10, 3), 0.1, imu),
        repeat=3)

    print(f"one 1 s interval, {m} sub-steps (transition_over): {one * 1e3:.2f} ms")
    print(f"one filter epoch, 10 sub-steps (transition_over): {epoch10 * 1e6:.0f} us "
          f"(3600 epochs: {3600 * epoch10:.2f} s)")
    print(f"one 1 s interval, exact Van Loan (no sub-steps): {van_loan * 1e6:.0f} us")
    print(f"batched: {epochs} intervals x {m} sub-steps in {batch * 1e3:.1f} ms "
          f"({batch / epochs * 1e3:.2f} ms per interval)")
    print(f"batched: 3600 epochs x 10 sub-steps (1 h of filter epochs) in {hour:.2f} s")
    print("CPU times above; load average " + " ".join(f"{v:.2f}" for v in os.getloadavg()))
    print(f"discretise_intervals_per_s={epochs / WALL['batch']:.1f}")
    print(f"discretise_intervals_per_cpu_s={rate:.1f}")
    return {"one_interval_s": one, "epoch10_s": epoch10, "van_loan_s": van_loan,
            "batched_intervals_per_s": rate, "hour_of_epochs_batched_s": hour}


if __name__ == "__main__":
    main()
