"""Kinematic drone: first-order tracking, acceleration limits, altitude hold, seeded noise."""

import dataclasses
import math

import numpy as np
import pytest
from uav_sim.dynamics import DroneBatch, DynamicsConfig, draw_noise, integrate

QUIET = DynamicsConfig(speed_noise_std=0.0, yaw_rate_noise_std=0.0, gust_probability=0.0)


def _fly(cfg, v_cmd, w_cmd, periods, period=0.25, n=1, z0=1.5):
    s = DroneBatch.zeros(n)
    for i in range(n):
        s.reset_one(i, np.array([2.0, 0.0, z0]), 0.0)
    hist = []
    for _ in range(periods):
        integrate(s, np.full(n, v_cmd), np.full(n, w_cmd), np.zeros((n, 4)), np.ones(n, bool), period, cfg)
        hist.append((s.v[0], s.w[0], s.pos[0].copy(), s.yaw[0]))
    return s, hist


def test_first_order_speed_response():
    cfg = DynamicsConfig(
        speed_noise_std=0.0,
        yaw_rate_noise_std=0.0,
        gust_probability=0.0,
        max_accel=100.0,
        substeps=50,
        speed_tau=0.2,
    )
    s, _ = _fly(cfg, 1.0, 0.0, 1, period=0.2)
    assert s.v[0] == pytest.approx(1.0 - math.exp(-1.0), abs=1e-9)  # one time constant: 63 %


def test_acceleration_limit():
    cfg = DynamicsConfig(speed_noise_std=0.0, yaw_rate_noise_std=0.0, gust_probability=0.0, max_accel=2.0)
    s, _ = _fly(cfg, 2.0, 0.0, 1)
    assert s.v[0] == pytest.approx(2.0 * 0.25, abs=1e-12)  # limit binds: 2 m/s^2 for 0.25 s
    speeds = [h[0] for h in _fly(QUIET, 2.0, 0.0, 8)[1]]
    assert np.all(np.diff(speeds) >= 0) and speeds[-1] == pytest.approx(2.0, abs=1e-3)


def test_turning_and_position_integration():
    s, hist = _fly(QUIET, 1.0, math.radians(60), 12)
    assert s.w[0] == pytest.approx(math.radians(60), abs=1e-4)
    yaws = np.unwrap([h[3] for h in hist])
    assert yaws[-1] > math.radians(120)
    assert np.linalg.norm(s.velocity()[0, :2]) == pytest.approx(1.0, abs=1e-3)


def test_altitude_hold_returns_to_reference():
    s = DroneBatch.zeros(1)
    s.reset_one(0, np.array([2.0, 0.0, 1.5]), 0.0)
    s.pos[0, 2] = 2.5
    for _ in range(12):
        integrate(s, np.ones(1), np.zeros(1), np.zeros((1, 4)), np.ones(1, bool), 0.25, QUIET)
    assert s.pos[0, 2] == pytest.approx(1.5, abs=0.01)


def _fly_gust(cfg: DynamicsConfig, gust: float, steps: int = 12) -> list[float]:
    """Altitudes (m) each 0.25 s step after a gust of ``gust`` m/s starts at 1.5 m."""
    s = DroneBatch.zeros(1)
    s.reset_one(0, np.array([2.0, 0.0, 1.5]), 0.0)
    noise = np.array([[0.0, 0.0, 1.0, gust]])
    z = []
    for i in range(steps):
        integrate(s, np.ones(1), np.zeros(1), noise if i == 0 else np.zeros((1, 4)), np.ones(1, bool),
                  0.25, cfg)
        z.append(float(s.pos[0, 2]))
    return z


def test_unrejected_gust_pushes_altitude():
    cfg = dataclasses.replace(QUIET, gust_rejection_tau=0.0)
    z = _fly_gust(cfg, 2.0, steps=5)
    assert z[-1] > 1.5 + 0.5  # the 1 m/s climb-rate limit cannot cancel a 2 m/s gust


def test_altitude_loop_rejects_a_gust():
    z = _fly_gust(QUIET, 2.0)  # 2.6 sigma of the default turbulence
    assert 0.1 < max(z) - 1.5 < 2.0 * 0.3  # pushed up by less than gust x tau, far from an overrun
    assert abs(z[-1] - 1.5) < 0.05
    slower = _fly_gust(dataclasses.replace(QUIET, gust_rejection_tau=0.6), 2.0)
    assert max(slower) > max(z)


def test_inactive_drones_do_not_move_and_noise_is_seeded():
    s = DroneBatch.zeros(2)
    for i in range(2):
        s.reset_one(i, np.array([2.0, float(i), 1.5]), 0.0)
    out = integrate(s, np.ones(2), np.zeros(2), np.zeros((2, 4)), np.array([True, False]), 0.25, QUIET)
    assert out.shape == (2, 5, 4)
    assert s.pos[1].tolist() == [2.0, 1.0, 1.5] and s.pos[0, 0] > 2.0
    a = draw_noise(np.random.default_rng(1), DynamicsConfig())
    b = draw_noise(np.random.default_rng(1), DynamicsConfig())
    assert np.array_equal(a, b) and a.shape == (4,)
