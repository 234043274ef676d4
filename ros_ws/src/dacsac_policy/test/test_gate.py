"""policy_node's flight gate without rclpy: stamp pairing, the answer cache, staleness, the command
clip and the camera fit (crop to the trained field of view, narrower cameras refused, blind frames)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from dacsac_policy.gate import AnswerCache, CameraFit, Staleness, StampPairs, clip_command

NS = 1_000_000_000


def test_pairs_complete_in_either_order_and_keep_a_bounded_backlog() -> None:
    pairs: StampPairs[str, str] = StampPairs(limit=3)
    assert pairs.add_depth(10, "d10") is None
    assert pairs.add_odom(10, "o10") == "d10"  # depth first
    assert pairs.add_odom(20, "o20") is None
    assert pairs.add_depth(20, "d20") == "o20"  # odometry first
    for k in range(5):
        pairs.add_depth(100 + k, f"d{k}")
    assert list(pairs.depth) == [102, 103, 104]  # the oldest unpaired ones go
    assert pairs.add_odom(100, "late") is None and 100 in pairs.odom


def test_answer_cache_repeats_an_answer_and_voids_on_rewind_only_in_lockstep() -> None:
    lock = AnswerCache(limit=4)
    lock.put(5, (1.0, 0.1))
    lock.put(6, (1.2, 0.0))
    assert lock.get(6) == (1.2, 0.0)
    assert lock.get(5) is None  # time went back: every old answer is void
    assert lock.get(6) is None
    live = AnswerCache(void_on_rewind=False)
    live.put(5, (1.0, 0.1))
    live.put(6, (1.2, 0.0))
    assert live.get(5) == (1.0, 0.1)  # a late best-effort frame keeps its sample
    small = AnswerCache(limit=2, void_on_rewind=False)
    for k in range(4):
        small.put(k, (float(k), 0.0))
    assert small.get(1) is None and small.get(2) == (2.0, 0.0) and small.get(3) == (3.0, 0.0)


def test_staleness_refuses_old_frames_and_missing_odometry() -> None:
    fresh = Staleness(depth_timeout_s=0.5, odom_timeout_s=0.5)
    now = 100 * NS
    assert "no odometry" in fresh.frame_refusal(now, now, steady=10.0)  # never any odometry
    fresh.note_odom(10.0)
    assert fresh.frame_refusal(now, now - NS // 10, steady=10.2) is None
    assert "0.600 s old" in fresh.frame_refusal(now, now - 6 * NS // 10, steady=10.2)
    assert "no odometry for more than odom_timeout 0.5 s" in fresh.frame_refusal(now, now, steady=10.6)
    assert fresh.watchdog(now, 10.2)[0] == "watchdog"  # no depth yet
    fresh.note_depth(10.2, now)
    assert fresh.watchdog(now + NS // 10, 10.3) is None
    assert fresh.watchdog(now + NS // 10, 10.8)[0] == "watchdog"  # nothing arrived since (steady clock)
    assert fresh.watchdog(now + NS, 10.3)[0] == "watchdog"  # the newest frame's stamp is old (node clock)
    fresh.note_depth(10.7, now + NS)
    assert fresh.watchdog(now + NS, 10.75) == ("watchdog_odom",
                                               "no odometry for more than odom_timeout 0.5 s")


@pytest.mark.parametrize(("v", "w", "out"), [
    (1.5, 0.2, (1.5, 0.2)), (3.0, -2.0, (2.0, -1.0)), (-3.0, 2.0, (-2.0, 1.0)),
    (math.nan, 0.0, None), (1.0, math.inf, None)])
def test_clip_command(v: float, w: float, out: tuple[float, float] | None) -> None:
    assert clip_command(v, w, 2.0, 1.0) == out


def _camera(width: int, height: int, f: float) -> tuple[int, int, float, float, float, float]:
    return width, height, f, f, (width - 1) / 2, (height - 1) / 2


def test_a_wider_camera_is_cropped_to_the_trained_field_of_view() -> None:
    fit = CameraFit(tolerance_deg=2.0)
    assert fit.set_info(_camera(128, 128, 40.0)) and not fit.set_info(_camera(128, 128, 40.0))
    fit.refresh((90.0, 90.0))  # 2 atan(64 / 40) = 116 deg wide: cropped to 90
    assert fit.error == "" and fit.crop is not None and fit.describe().startswith("rows ")
    frame, key, why = fit.fit(np.full((128, 128), 5.0, np.float32), False, 20.0, 0.4)
    assert key == "" and frame is not None and frame.shape[0] < 128 and frame.shape[1] < 128
    blind, key, why = fit.fit(np.full((128, 128), np.nan, np.float32), False, 20.0, 0.4)
    assert blind is None and key == "blind" and "blind" in why


def test_a_d435_is_narrower_than_a_square_90_degree_actor_and_refused() -> None:
    """A RealSense D435 depth stream (848 x 480, fx = fy ~ 427 px: about 89 x 59 deg) for an actor
    trained on a square 90 x 90 deg camera: refused, zero velocity, with the reason."""
    fit = CameraFit(tolerance_deg=2.0)
    fit.set_info(_camera(848, 480, 427.0))
    fit.refresh((90.0, 90.0))
    assert fit.crop is None and "vertical field of view (58.7 deg" in fit.error and "narrower" in fit.error
    frame, key, why = fit.fit(np.full((480, 848), 3.0, np.float32), False, 20.0, 0.4)
    assert frame is None and key == "fov" and why.startswith("camera refused")


def test_camera_info_required_and_missing_or_mismatched() -> None:
    fit = CameraFit()
    frame, key, why = fit.fit(np.full((32, 32), 3.0, np.float32), True, 20.0, 0.4)
    assert frame is None and key == "camera_info" and "no depth/camera_info yet" in why
    fit.set_info(_camera(64, 64, 32.0))
    fit.refresh(None)  # no actor yet: no crop
    frame, key, why = fit.fit(np.full((32, 32), 3.0, np.float32), True, 20.0, 0.4)
    assert frame is None and "camera_info is 64x64 but the image 32x32" in why
    frame, key, _ = fit.fit(np.full((32, 32), 3.0, np.float32), False, 20.0, 0.4)
    assert frame is not None and frame.shape == (32, 32)


ACTOR = Path(__file__).resolve().parents[4] / "models" / "dacsac_env12_actor.safetensors"


def test_decide_flies_the_shipped_actor_within_the_limits() -> None:
    from dacsac_policy.gate import decide
    from dacsac_policy.policy import Policy

    policy = Policy.from_checkpoint(str(ACTOR))
    depth = np.full((64, 64), 8.0, np.float32)
    d = decide(policy, depth, (1.0, 0.0, 0.0), (50.0, 0.0), True, 1.0, 0.2)
    assert d.command is not None and abs(d.command[0]) <= 1.0 and abs(d.command[1]) <= 0.2
    assert d.inference_s is not None and d.inference_s > 0
    assert decide(None, depth, None, None, True, 2.0, 1.0).key == "no_weights"
    waits = decide(policy, depth, (1.0, 0.0, 0.0), None, True, 2.0, 1.0, wait_for_goal=True)
    assert waits.wait and waits.command is None
    no_odom = decide(policy, depth, None, (50.0, 0.0), True, 2.0, 1.0, wait_for_goal=True)
    assert no_odom.key == "state" and "no odom" in no_odom.reason


def test_decide_refuses_a_non_finite_output_and_a_failing_network() -> None:
    from types import SimpleNamespace

    from dacsac_policy.gate import decide

    class Broken:  # what a corrupt actor would give: the network's outputs, not a real actor
        config = SimpleNamespace(encoder=SimpleNamespace(state_dim=0))

        def __init__(self, out: object) -> None:
            self.out = out

        def act(self, depth: np.ndarray, state: object, deterministic: bool) -> object:
            if isinstance(self.out, Exception):
                raise self.out
            return self.out

        def twist(self, action: object) -> tuple[float, float]:
            return action  # type: ignore[return-value]

    depth = np.full((8, 8), 3.0, np.float32)
    nan = decide(Broken((math.nan, 0.0)), depth, None, None, True, 2.0, 1.0)
    assert nan.key == "nan" and nan.error and nan.command is None
    fails = decide(Broken(RuntimeError("shape mismatch")), depth, None, None, True, 2.0, 1.0)
    assert fails.key == "inference" and "shape mismatch" in fails.reason
