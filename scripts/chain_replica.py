"""fly-mavlink's chain in one process, in simulated time, with each of its parts switchable: to find
which part of the chain moves its success rate away from `dacsac eval`'s (docs/real_drone.md, "The
4 Hz gap").

What it flies, per round, as fly-mavlink's processes do (no ROS, no MAVLink, no real time):
  vehicle   dacsac_drone.vehicle_dynamics at --physics Hz in local NED (WorldPlacement, heading 90 deg),
            judged by sim_world.RoundJudge; start pose sim_world.start_pose(world, seed + round)
  camera    160 x 120 16UC1 mm, 106 deg (vehicle_node's default driver) every 1 / --rate s, the first
            frame a uniform random time after the enable with --random-frame-phase (a real camera runs
            before the enable; the command then in force is the one for the start pose)
  policy    policy_node's pipeline: decode_depth_image, CameraFit's crop to the actor's field of view,
            heading_state from the true pose and the world's goal, the deterministic action, clip
  latency   the command reaches the bridge --latency s (uniform up to --latency-max) after its frame
  bridge    a body-frame setpoint at --setpoint-rate Hz (a random phase with --random-phase), the
            enable ramp over --ramp s, turned into NED with the yaw at receipt (PX4 / ArduPilot)
--unicycle replaces the vehicle's NED velocity loop by uav_sim's model (the velocity along the
heading, its forward speed lagging): the one difference of airframes the 4 Hz gap came from.

    python scripts/chain_replica.py --world env3 --rounds 100 --random-phase --random-frame-phase \\
        --velocity-lag 0.25 --yaw-rate-lag 0.15 --json docs/results/chain_replica_env3_lag_0_25.json
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import platform
import sys
from pathlib import Path

import numpy as np
import torch
from dacsac_drone.sim_world import RoundJudge, WorldPlacement, depth_to_millimetres, start_pose
from dacsac_drone.vehicle_dynamics import DynamicsConfig, VehicleState, VelocityTarget, body_to_ned, step
from dacsac_policy.gate import CameraFit, clip_command
from dacsac_policy.policy import Policy
from dacsac_policy.preprocess import decode_depth_image, heading_state
from uav_sim.camera import CameraConfig
from uav_sim.depth import AnalyticDepthCamera
from uav_sim.task import Outcome
from uav_sim.world import load_world

REPO = Path(__file__).resolve().parents[1]
WIDTH, HEIGHT, HFOV_DEG, MAX_RANGE = 160, 120, 106.0, 20.0  # vehicle_node's default driver


def parse(argv: list[str] | None = None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--world", default="env3")
    ap.add_argument("--rounds", type=int, default=20)
    ap.add_argument("--seed", type=int, default=20_000, help="round r (from 1) starts as seed + r")
    ap.add_argument("--checkpoint", type=Path, default=REPO / "models" / "dacsac_env12_actor.safetensors")
    ap.add_argument("--rate", type=float, default=4.0, help="camera frames per second")
    ap.add_argument("--latency", type=float, default=0.02, help="frame to bridge (s)")
    ap.add_argument("--latency-max", type=float, default=None, help="uniform latency up to this (s)")
    ap.add_argument("--setpoint-rate", type=float, default=20.0)
    ap.add_argument("--physics", type=float, default=50.0)
    ap.add_argument("--ramp", type=float, default=2.0, help="enable ramp (s), 0 = none")
    ap.add_argument("--velocity-lag", type=float, default=0.15)
    ap.add_argument("--yaw-rate-lag", type=float, default=0.08)
    ap.add_argument("--max-speed", type=float, default=2.0)
    ap.add_argument("--max-yaw-rate-deg", type=float, default=60.0)
    ap.add_argument("--random-phase", action="store_true", help="random setpoint phase per round")
    ap.add_argument("--random-frame-phase", action="store_true", help="random first frame per round")
    ap.add_argument("--unicycle", action="store_true", help="uav_sim's motion model instead")
    ap.add_argument("--time-limit", type=float, default=100.0)
    ap.add_argument("--json", type=Path)
    return ap.parse_args(argv)


class Chain:
    """The parts that stay from round to round: world, camera, crop, actor, airframe."""

    def __init__(self, a: argparse.Namespace) -> None:
        self.a = a
        self.world = load_world(a.world)
        self.policy = Policy.from_checkpoint(a.checkpoint)
        cfg = CameraConfig(width=WIDTH, height=HEIGHT, hfov_deg=HFOV_DEG, max_range=MAX_RANGE)
        self.camera = AnalyticDepthCamera(self.world, cfg)
        self.fit = CameraFit(2.0)
        self.fit.set_info((WIDTH, HEIGHT, *cfg.intrinsics))
        self.fit.refresh(self.policy.fov_deg, self.policy.camera)
        st = self.world.start
        self.place = WorldPlacement(st.x, st.y, math.radians(90.0))
        self.dyn = DynamicsConfig(time_constant_s=a.velocity_lag, yaw_time_constant_s=a.yaw_rate_lag)

    def command(self, st: VehicleState) -> tuple[float, float]:
        """policy_node's answer to a frame rendered at the vehicle's pose now: (v m/s, w rad/s FLU)."""
        p = self.place.ned_to_world(st.position_tuple())
        yaw = self.place.yaw_ned_to_world(st.yaw)
        mm = depth_to_millimetres(self.camera.render(p, yaw), MAX_RANGE)
        depth = decode_depth_image("16UC1", HEIGHT, WIDTH, 2 * WIDTH, mm.tobytes(), False, MAX_RANGE)
        depth, _, why = self.fit.fit(depth, True, MAX_RANGE, 0.4)
        if depth is None:
            raise RuntimeError(why)
        g = self.world.goal
        action = self.policy.act(depth, heading_state(p[0], p[1], yaw, g[0], g[1]))
        limit_w = math.radians(self.a.max_yaw_rate_deg)
        cmd = clip_command(*self.policy.twist(action), self.a.max_speed, limit_w)
        return cmd if cmd is not None else (0.0, 0.0)

    def move(self, st: VehicleState, target: VelocityTarget, speed: list[float], dt: float) -> None:
        """One physics step: the vehicle's NED loop, or uav_sim's along-heading model (--unicycle)."""
        if not self.a.unicycle:
            step(st, target, dt, self.dyn)
            return
        v_goal = math.hypot(target.velocity[0], target.velocity[1])
        speed[0] += (v_goal - speed[0]) * min(1.0, dt / self.dyn.time_constant_s)
        st.yaw_rate += (target.yaw_rate - st.yaw_rate) * min(1.0, dt / self.dyn.yaw_time_constant_s)
        yaw = st.yaw + st.yaw_rate * dt
        st.yaw = math.atan2(math.sin(yaw), math.cos(yaw))
        st.velocity = [speed[0] * math.cos(st.yaw), speed[0] * math.sin(st.yaw), 0.0]
        for i in range(3):
            st.position[i] += st.velocity[i] * dt

    def fly(self, number: int) -> dict:
        a = self.a
        rng = np.random.default_rng(a.seed + number)
        pos, yaw = start_pose(self.world, a.seed + number)
        st = VehicleState(list(self.place.world_to_ned(pos)), [0.0, 0.0, 0.0],
                          self.place.yaw_world_to_ned(yaw))
        judge = RoundJudge(self.world)
        dt, period, sp_period = 1.0 / a.physics, 1.0 / a.rate, 1.0 / a.setpoint_rate
        next_frame = rng.uniform(0.0, period) if a.random_frame_phase else 0.0
        next_sp = rng.uniform(0.0, sp_period) if a.random_phase else 0.0
        cmd = self.command(st) if a.random_frame_phase else (0.0, 0.0)  # the answer in force at enable
        pending: list[tuple[float, tuple[float, float]]] = []
        target, speed, t = VelocityTarget((0.0, 0.0, 0.0), 0.0, drifts=False), [0.0], 0.0
        while t < a.time_limit and judge.outcome is Outcome.RUNNING:
            if t >= next_frame - 1e-9:
                hi = a.latency if a.latency_max is None else a.latency_max
                pending.append((t + rng.uniform(a.latency, hi), self.command(st)))
                next_frame += period
            while pending and pending[0][0] <= t + 1e-9:
                cmd = pending.pop(0)[1]
            if t >= next_sp - 1e-9:
                k = min(1.0, t / a.ramp) if a.ramp > 0 else 1.0
                # FLU -> FRD: the yaw rate changes sign; body -> NED with the yaw at receipt
                velocity = body_to_ned((cmd[0] * k, 0.0, 0.0), st.yaw)
                target = VelocityTarget(velocity, -cmd[1] * k, drifts=False)
                next_sp += sp_period
            self.move(st, target, speed, dt)
            t += dt
            judge.check(self.place.ned_to_world(st.position_tuple()), t)
        outcome = "max_steps" if judge.outcome is Outcome.RUNNING else judge.outcome.value
        end = self.place.ned_to_world(st.position_tuple())
        return {"round": number, "outcome": outcome, "flight_time_s": round(t, 2),
                "end_position": [round(c, 3) for c in end]}


def main(argv: list[str] | None = None) -> int:
    a = parse(argv)
    torch.set_num_threads(1)
    chain = Chain(a)
    rounds = []
    for r in range(1, a.rounds + 1):
        rounds.append(chain.fly(r))
        if rounds[-1]["outcome"] != "arrived":
            print(f"round {r}: {rounds[-1]['outcome']} at {rounds[-1]['end_position']}", flush=True)
    outcomes = [r["outcome"] for r in rounds]
    kinds = ("arrived", "collision", "max_steps", "height_overrun")
    summary = {"rounds": len(rounds), "successes": outcomes.count("arrived"),
               "success_rate": outcomes.count("arrived") / len(rounds),
               "outcomes": {o: outcomes.count(o) for o in kinds}}
    args = sys.argv[1:] if argv is None else argv
    report = {"command": "python scripts/chain_replica.py " + " ".join(args),
              "options": {k: str(v) if isinstance(v, Path) else v for k, v in vars(a).items()},
              "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
              "machine": f"{platform.node()} {platform.machine()}, {platform.platform()}",
              "summary": summary, "rounds": rounds}
    print(f"chain_replica {a.world}: success {summary['success_rate']:.3f} {summary['outcomes']}")
    if a.json:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(json.dumps(report, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
