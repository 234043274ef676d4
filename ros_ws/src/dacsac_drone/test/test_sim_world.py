"""sim_world: the world in local NED, CorridorEnv's start pose, how a round ends, 16UC1 depth."""

from __future__ import annotations

import math

import numpy as np
import pytest
from dacsac_drone.sim_world import (
    RoundJudge,
    WorldPlacement,
    depth_to_millimetres,
    start_pose,
    uav_sim_airframe,
)
from dacsac_drone.vehicle_dynamics import DynamicsConfig, VehicleState, VelocityTarget, body_to_ned, step
from uav_sim.dynamics import DroneBatch, integrate
from uav_sim.dynamics import DynamicsConfig as UavDynamics
from uav_sim.env import CorridorEnv
from uav_sim.task import Outcome
from uav_sim.world import load_world


@pytest.mark.parametrize("heading_deg", [0.0, 90.0, -135.0, 17.0])
def test_placement_round_trips_and_keeps_the_world_right_handed(heading_deg: float) -> None:
    pl = WorldPlacement(2.0, 0.5, math.radians(heading_deg))
    p = (12.0, -3.0, 1.5)
    assert pl.ned_to_world(pl.world_to_ned(p)) == pytest.approx(p)
    assert pl.world_to_ned((2.0, 0.5, 1.5)) == pytest.approx((0.0, 0.0, -1.5))  # home, 1.5 m up
    ahead = pl.world_to_ned((3.0, 0.5, 0.0))  # 1 m along world +x: toward the heading
    assert ahead[:2] == pytest.approx((math.cos(pl.heading), math.sin(pl.heading)))
    left = pl.world_to_ned((2.0, 1.5, 0.0))  # world +y is left of +x: 90 deg anticlockwise
    assert left[:2] == pytest.approx((math.cos(pl.heading - math.pi / 2), math.sin(pl.heading - math.pi / 2)))
    for yaw in (0.0, 0.4, -2.0):
        yaw_ned = pl.yaw_world_to_ned(yaw)
        assert pl.yaw_ned_to_world(yaw_ned) == pytest.approx(yaw)
        # flying 1 m forward in NED at that yaw is flying 1 m forward in the world at `yaw`
        step = body_to_ned((1.0, 0.0, 0.0), yaw_ned)
        moved = pl.ned_to_world((step[0], step[1], 0.0))
        assert (moved[0] - 2.0, moved[1] - 0.5) == pytest.approx((math.cos(yaw), math.sin(yaw)))


def test_start_pose_is_corridor_envs_for_the_same_seed() -> None:
    world = load_world("env1")
    env = CorridorEnv(world, seed=123)
    _obs, info = env.reset()
    env.close()
    pos, yaw = start_pose(world, 123)
    assert pos == pytest.approx(info["position"])
    assert yaw == pytest.approx(info["yaw"])
    assert pos != start_pose(world, 124)[0]


def test_the_judge_ends_a_round_as_corridor_env_does() -> None:
    world = load_world("env3")
    judge = RoundJudge(world)
    assert judge.check((2.0, 0.0, 1.5), 0.0) is Outcome.RUNNING
    # a wall of env3 stands at x = 17 with its opening at y in [-3.5, -1.5]
    assert judge.check((17.0, -2.5, 1.5), 1.0) is Outcome.RUNNING
    assert judge.check((16.75, 2.0, 1.2), 2.0) is Outcome.COLLISION  # 0.15 m from the wall, radius 0.3
    assert judge.check((54.5, 0.0, 1.5), 3.0) is Outcome.COLLISION  # the first event is kept
    assert judge.end_time == 2.0 and judge.min_height == pytest.approx(1.2)
    judge.reset()
    assert judge.check((54.5, 0.0, 1.5), 4.0) is Outcome.ARRIVED
    judge.reset()
    assert judge.check((5.0, 0.0, 0.45), 5.0) is Outcome.HEIGHT_OVERRUN  # below altitude.min 0.5


def test_depth_goes_out_in_millimetres_with_no_return_at_max_range() -> None:
    depth = np.array([[0.2, 1.2345, 25.0], [np.nan, np.inf, 20.0]], dtype=np.float32)
    mm = depth_to_millimetres(depth, 20.0)
    assert mm.dtype == np.uint16
    assert mm.tolist() == [[200, 1234, 20000], [0, 20000, 20000]] or mm.tolist() == [
        [200, 1235, 20000], [0, 20000, 20000]]


def _turn_end_uav_sim(v: float, w: float, steps: int) -> tuple[float, float]:
    """uav_sim's drone (noise off) from 2 m/s straight along +x: (v m/s, w rad/s) for steps of 0.25 s."""
    cfg = UavDynamics(speed_noise_std=0.0, yaw_rate_noise_std=0.0, gust_probability=0.0)
    s = DroneBatch.zeros(1)
    s.reset_one(0, np.array([0.0, 0.0, 1.5]), 0.0)
    s.v[0] = 2.0
    for _ in range(steps):
        integrate(s, np.array([v]), np.array([w]), np.zeros((1, 4)), np.array([True]), 0.25, cfg)
    return float(s.pos[0, 0]), float(s.pos[0, 1])


def _turn_end_vehicle(airframe: DynamicsConfig, v: float, w: float, steps: int) -> tuple[float, float]:
    """The vehicle as vehicle_node flies it: 50 Hz physics, the bridge's body-frame setpoint (FRD: yaw rate
    -w) re-sent at 20 Hz and turned into NED with the yaw at receipt; heading East = world +x."""
    pl = WorldPlacement(0.0, 0.0, math.pi / 2)
    st = VehicleState([0.0, 0.0, -1.5], [0.0, 2.0, 0.0], pl.yaw_world_to_ned(0.0))
    target = None
    for i in range(round(steps * 0.25 * 50)):
        if i == 0 or (2 * i) // 5 != (2 * i - 2) // 5:  # a 20 Hz setpoint arrived in this 50 Hz step
            target = VelocityTarget(body_to_ned((v, 0.0, 0.0), st.yaw), -w, drifts=False)
        step(st, target, 0.02, airframe)
    x, y, _ = pl.ned_to_world(st.position_tuple())
    return x, y


def test_the_vehicle_turns_as_uav_sims_drone_does() -> None:
    """The 4 Hz gap (docs/real_drone.md): the vehicle tracks a NED velocity, so in a turn it carries on
    toward what it turns from for about its velocity lag; with its former 0.25 s / 0.15 s lags it ended a
    braking full-rate right turn (1 m/s, 60 deg/s, 1.5 s from 2 m/s straight) 0.36 m from where
    uav_sim's drone ends it, 0.24 m further ahead, and the actor lost Env3 rounds at the wall it turned
    along. uav_sim's own lags bring it within 0.13 m (what is left is the NED velocity loop itself)."""
    assert uav_sim_airframe() == DynamicsConfig(time_constant_s=UavDynamics().speed_tau,
                                                yaw_time_constant_s=UavDynamics().yaw_rate_tau)
    v, w, steps = 1.0, -math.radians(60.0), 6
    ux, uy = _turn_end_uav_sim(v, w, steps)
    assert (ux, uy) == pytest.approx((1.22, -0.87), abs=0.02)  # a 90 deg right turn, braking
    x, y = _turn_end_vehicle(uav_sim_airframe(), v, w, steps)
    assert math.hypot(x - ux, y - uy) < 0.2
    x, y = _turn_end_vehicle(DynamicsConfig(time_constant_s=0.25, yaw_time_constant_s=0.15), v, w, steps)
    assert math.hypot(x - ux, y - uy) > 0.3 and x - ux > 0.2  # the former airframe overshoots ahead
