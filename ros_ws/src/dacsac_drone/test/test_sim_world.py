"""sim_world: the world in local NED, CorridorEnv's start pose, how a round ends, 16UC1 depth."""

from __future__ import annotations

import math

import numpy as np
import pytest
from dacsac_drone.sim_world import RoundJudge, WorldPlacement, depth_to_millimetres, start_pose
from dacsac_drone.vehicle_dynamics import body_to_ned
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
