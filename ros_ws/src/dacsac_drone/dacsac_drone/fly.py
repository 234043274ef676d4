"""Fly the whole real-drone chain over MAVLink in real time: N rounds in a uav_sim world.

    dacsac fly-mavlink --autopilot px4 --world env1 --rounds 20 \\
        --checkpoint models/dacsac_env12_actor.safetensors --json docs/results/fly_px4_env1.json

On its own ROS domain it starts the simulated vehicle (dacsac_drone vehicle_node: PX4 or ArduPilot
Copter rules, a RealSense-style 16UC1 depth driver at --camera-rate), policy_node with
dacsac_bringup/config/drone.yaml, mavlink_bridge with drone.yaml and the mission node
(dacsac_drone.chain). Each round: the vehicle is put back at CorridorEnv's start pose for seed +
round; the operator tells the mission where the goal and safety zone lie relative to where the
drone now stands and waits for the policy's first live command (a pre-flight check); the scripted
pilot (dacsac_drone.pilot) arms, switches to OFFBOARD / GUIDED and enables the bridge. The round
ends at a collision or height overrun (the vehicle's judge, as CorridorEnv decides), on arrival in
the world's safety zone, when the mission aborts, or after --time-limit s (timeout, as eval's
max_steps: 400 steps of 0.25 s = 100 s); then the pilot takes over. Should the bridge drop to hold
by itself mid-round (no live command for cmd_timeout), the pilot engages again, as a pilot would
(at most 3 times); each such hold is listed in the round's "holds".

Reported per round and in total as `dacsac eval` does (success rate, outcomes: arrived, collision,
max_steps = timeout, height_overrun, aborted), plus flight time (s, enable to the end), min height
(m) and the latency from a depth frame's publication to the first MAVLink setpoint the vehicle
received after the policy's answer to it (ms, p50 / p99 / max). Writes a JSON (--json, and
results.json in --out).
"""

from __future__ import annotations

import argparse
import contextlib
import datetime
import json
import math
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any

from dacsac_ros.domains import (
    NoFreeDomainError,
    add_domain_argument,
    announce_domain,
    child_domain_environment,
    stack_domain,
)
from uav_sim.world import World, load_world

from dacsac_drone.chain import BRIDGE_OVERRIDES, DEFAULT_CHECKPOINT, Chain, ChainConfig
from dacsac_drone.modes import ARDUPILOT, PX4
from dacsac_drone.pilot import PilotError, ScriptedPilot
from dacsac_drone.sim_world import uav_sim_airframe

OUTCOMES = ("arrived", "collision", "max_steps", "height_overrun", "aborted")
EVAL_TIME_LIMIT_S = 400 * 0.25  # dacsac eval's max_steps x control_period
MAX_REENGAGE = 3
DRONE_DEPTH_TIMEOUT_S = 0.3  # drone.yaml's policy_node depth_timeout
AIRFRAME = uav_sim_airframe()  # vehicle_node's default airframe


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--autopilot", choices=(PX4, ARDUPILOT), default=PX4)
    parser.add_argument("--world", default="env1", help="uav_sim world (env1, env2, env3 or a YAML)")
    parser.add_argument("--rounds", type=int, default=5, help="rounds to fly (default 5)")
    parser.add_argument("--checkpoint", type=Path, default=DEFAULT_CHECKPOINT, help="actor or checkpoint")
    parser.add_argument("--seed", type=int, default=20_000, help="round r starts as CorridorEnv seed + r")
    parser.add_argument("--camera-rate", type=float, default=30.0,
                        help="depth frames per second (30); below 6.7 Hz policy_node's depth_timeout and "
                             "the bridge's cmd_timeout become two frame periods")
    parser.add_argument("--heading-deg", type=float, default=90.0,
                        help="compass heading of the corridor in the autopilot's frame (90 = East, "
                             "where drone.yaml's geofence lies)")
    parser.add_argument("--max-speed", type=float, default=None,
                        help="policy_node max_speed and bridge max_horizontal_speed, m/s (default: "
                             "drone.yaml's 1.0; the actor was trained up to 2.0)")
    parser.add_argument("--max-yaw-rate-deg", type=float, default=None,
                        help="policy_node max_yaw_rate and the bridge's, deg/s (default: drone.yaml's 45; "
                             "the actor was trained up to 60)")
    parser.add_argument("--velocity-lag", type=float, default=None,
                        help="the simulated vehicle's velocity-loop lag, s (default: uav_sim's drone, "
                             f"{AIRFRAME.time_constant_s:g} s, the one dacsac eval flies)")
    parser.add_argument("--yaw-rate-lag", type=float, default=None,
                        help="its yaw-rate-loop lag, s (default: uav_sim's drone, "
                             f"{AIRFRAME.yaw_time_constant_s:g} s)")
    parser.add_argument("--time-limit", type=float, default=EVAL_TIME_LIMIT_S,
                        help=f"s of flight before a round is a timeout (default {EVAL_TIME_LIMIT_S:g})")
    parser.add_argument("--out", type=Path, default=Path("runs/fly-mavlink"), help="logs and results.json")
    parser.add_argument("--json", type=Path, help="also write the JSON report here")
    parser.add_argument("--verbose", action="store_true", help="echo the nodes' output")
    add_domain_argument(parser)


def mission_for_start(world: World, position: list[float], yaw: float) -> dict[str, float]:
    """The mission parameters (corridor frame of a drone at world `position` / `yaw`): the world's goal
    point; the safety zone from its near edge on the goal's line onward, as wide as the zone's corners
    reach; the corridor's walls as the mission geofence (0.5 m margin; the walls themselves are the
    vehicle's collision)."""
    c, s = math.cos(yaw), math.sin(yaw)

    def local(x: float, y: float) -> tuple[float, float]:
        dx, dy = x - position[0], y - position[1]
        return c * dx + s * dy, -s * dx + c * dy

    z, cor = world.safety_zone, world.corridor
    gx, gy = local(world.goal[0], world.goal[1])
    near, _ = local(z.x_min, world.goal[1])
    zone = [local(x, y) for x in (z.x_min, z.x_max) for y in (z.y_min, z.y_max)]
    walls = [local(x, y) for x in (0.0, cor.length) for y in (-cor.width / 2, cor.width / 2)]
    return {"goal_x": gx, "goal_y": gy, "zone_x_min": near, "zone_x_max": max(p[0] for p in zone) + 1.0,
            "zone_y_min": min(p[1] for p in zone), "zone_y_max": max(p[1] for p in zone),
            "fence_x_min": min(p[0] for p in walls) - 0.5, "fence_x_max": max(p[0] for p in walls) + 0.5,
            "fence_y_min": min(p[1] for p in walls) - 0.5, "fence_y_max": max(p[1] for p in walls) + 0.5}


def prepare_round(chain: Chain, world: World) -> int:
    """Next round: the vehicle back at its start, the mission told the goal; returns the round number."""
    op = chain.operator
    ok, text = op.call("sim/reset")
    if not ok:
        raise RuntimeError(text)
    number = int(text.split()[-1])
    op.wait_for(lambda: op.status.get("round") == number and op.status.get("outcome") == "running", 10,
                f"sim/status of round {number}")
    st = dict(op.status)
    op.set_mission(mission_for_start(world, st["position"], st["yaw"]))
    ok, text = op.call("mission/reset")
    if not ok or not text.startswith("waiting"):
        raise RuntimeError(f"mission/reset: {text}")
    op.wait_for(lambda: op.mission_state.startswith("waiting"), 10, "mission waiting")
    asked = time.monotonic()  # pre-flight check: the policy answers with a live command
    op.wait_for(lambda: op.last_live_cmd > asked, 15, "a live cmd_vel from policy_node")
    return number


def fly_round(chain: Chain, pilot: ScriptedPilot, number: int, time_limit: float) -> dict[str, Any]:
    """Engage, wait for the end of the round, take over; the round's record."""
    op = chain.operator
    pilot.engage(timeout=15.0)
    started = time.monotonic()

    def ended() -> bool:
        s, m = op.status, op.mission_state
        return (s.get("outcome") != "running" or m.startswith("aborted") or m == "arrived"
                or time.monotonic() - started > time_limit or bool(chain.dead()))

    holds: list[str] = []  # the bridge dropped to hold by itself (a stale command): the pilot re-engages
    while True:
        op.wait_for(lambda: ended() or op.mission_state.startswith("waiting: paused"), time_limit + 30.0,
                    f"the end of round {number}")
        if not ended():
            # a crash also pauses the mission (the vehicle's land mode drops the bridge to hold), and the
            # pause may be heard before the sim/status that reports the crash: the first status sent
            # after the pause was seen decides (monotonic clocks are shared by the processes)
            paused_at = time.monotonic()
            with contextlib.suppress(TimeoutError):
                op.wait_for(lambda t=paused_at: ended() or op.status.get("t", 0.0) > t, 2.0,
                            "a status after the pause")
        if ended():
            break
        holds.append(op.bridge.get("last_event", ""))
        if len(holds) > MAX_REENGAGE:
            op.wait_for(ended, time_limit + 30.0, f"the end of round {number}")
            break
        try:
            pilot.engage(timeout=15.0)
        except PilotError as exc:
            holds.append(f"re-engage failed: {exc}")
    if op.mission_state == "arrived" and op.status.get("outcome") == "running":
        # the mission's zone edge and the world's may differ by centimetres: let the judge see it
        with contextlib.suppress(TimeoutError):
            op.wait_for(lambda: op.status.get("outcome") != "running", 3.0, "the world's arrival")
    s, mission = dict(op.status), op.mission_state
    now = time.monotonic()
    if s.get("outcome") != "running":
        outcome = s["outcome"]
    elif mission.startswith("aborted"):
        outcome = "aborted"
    else:
        outcome = "max_steps"
    end = s.get("ended_t") or now
    if pilot.status is not None and pilot.status.external_control:
        pilot.take_over()
    return {"round": number, "outcome": outcome, "mission": mission, "flight_time_s": round(end - started, 3),
            "min_height_m": s.get("min_height"), "end_position": s.get("position"),
            "latency_ms": s.get("latency_ms"), "holds": holds, "dead": chain.dead()}


def summarize(rounds: list[dict[str, Any]]) -> dict[str, Any]:
    counts = {o: sum(r["outcome"] == o for r in rounds) for o in OUTCOMES}
    n = len(rounds)
    lat = [r["latency_ms"] for r in rounds if r.get("latency_ms") and r["latency_ms"]["count"]]
    arrived = [r["flight_time_s"] for r in rounds if r["outcome"] == "arrived"]
    heights = [r["min_height_m"] for r in rounds if r["min_height_m"] is not None]
    return {
        "rounds": n, "successes": counts["arrived"], "success_rate": counts["arrived"] / n if n else 0.0,
        "outcomes": counts, "rounds_with_holds": sum(bool(r.get("holds")) for r in rounds),
        "mean_flight_time_arrived_s": round(sum(arrived) / len(arrived), 2) if arrived else None,
        "min_height_m": min(heights) if heights else None,
        "latency_ms_p50_median": _median([x["p50"] for x in lat]),
        "latency_ms_p99_max": max((x["p99"] for x in lat), default=None),
        "latency_ms_max": max((x["max"] for x in lat), default=None),
    }


def _median(values: list[float]) -> float | None:
    v = sorted(values)
    return None if not v else (v[len(v) // 2] if len(v) % 2 else 0.5 * (v[len(v) // 2 - 1] + v[len(v) // 2]))


def run(args: argparse.Namespace, env: dict[str, str], domain_id: int) -> dict[str, Any]:
    world = load_world(args.world)
    policy: dict[str, Any] = {}
    bridge: dict[str, Any] = {}
    if 2.0 / args.camera_rate > DRONE_DEPTH_TIMEOUT_S:  # a slow camera: two frame periods of grace
        policy["depth_timeout"] = 2.0 / args.camera_rate
        bridge["cmd_timeout"] = max(BRIDGE_OVERRIDES["cmd_timeout"], 2.0 / args.camera_rate)
    if args.max_speed is not None:
        policy["max_speed"] = bridge["max_horizontal_speed"] = args.max_speed
    if args.max_yaw_rate_deg is not None:
        policy["max_yaw_rate"] = bridge["max_yaw_rate"] = math.radians(args.max_yaw_rate_deg)
    lags = {"velocity_lag": AIRFRAME.time_constant_s if args.velocity_lag is None else args.velocity_lag,
            "yaw_rate_lag": AIRFRAME.yaw_time_constant_s if args.yaw_rate_lag is None else args.yaw_rate_lag}
    cfg = ChainConfig(args.autopilot, args.world, args.checkpoint, args.seed, args.heading_deg,
                      args.camera_rate, log_dir=args.out / "logs", vehicle=dict(lags), policy=policy,
                      bridge=bridge)
    chain = Chain(cfg, env, domain_id, echo=sys.stderr if args.verbose else None)
    pilot = None
    rounds: list[dict[str, Any]] = []
    try:
        pilot = ScriptedPilot(chain.pilot_url, args.autopilot, chain.operator.enable)
        for _ in range(args.rounds):
            number = prepare_round(chain, world)
            record = fly_round(chain, pilot, number, args.time_limit)
            rounds.append(record)
            lat = record["latency_ms"] or {}
            print(f"fly-mavlink: round {number} {record['outcome']} in {record['flight_time_s']:.1f} s, min "
                  f"height {record['min_height_m']}, latency p50 {lat.get('p50')} ms p99 {lat.get('p99')} ms",
                  flush=True)
            if record["dead"]:
                raise RuntimeError(f"{record['dead']} exited:\n" + chain.tail(record["dead"][0]))
    finally:
        if pilot is not None:
            pilot.close()
        chain.stop()
    return {"command": "dacsac fly-mavlink " + " ".join(sys.argv[2:]) if len(sys.argv) > 2 else "",
            "autopilot": args.autopilot, "world": args.world, "checkpoint": str(args.checkpoint),
            "seed": args.seed, "camera_rate_hz": args.camera_rate, "heading_deg": args.heading_deg,
            "max_speed": args.max_speed, "max_yaw_rate_deg": args.max_yaw_rate_deg,
            "time_limit_s": args.time_limit,
            "velocity_lag_s": lags["velocity_lag"], "yaw_rate_lag_s": lags["yaw_rate_lag"],
            "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
            "machine": f"{platform.node()} {platform.machine()} {os.cpu_count()} CPUs, {platform.platform()}",
            "summary": summarize(rounds), "rounds": rounds}


def main(args: argparse.Namespace) -> int:
    if args.rounds < 1:
        print("fly-mavlink: --rounds must be >= 1", file=sys.stderr)
        return 2
    try:
        with stack_domain(args.domain_id, os.environ) as domain:
            announce_domain("fly-mavlink", domain)
            env = child_domain_environment(domain, os.environ)
            report = run(args, env, domain.domain_id)
    except (ValueError, NoFreeDomainError, RuntimeError, TimeoutError) as exc:
        print(f"fly-mavlink: {exc}", file=sys.stderr)
        return 1
    text = json.dumps(report, indent=2)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "results.json").write_text(text + "\n")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(text + "\n")
    s = report["summary"]
    print(f"fly-mavlink {args.autopilot} {args.world}: success {s['success_rate']:.3f} "
          f"({s['successes']}/{s['rounds']}), outcomes {s['outcomes']}, latency p50 "
          f"{s['latency_ms_p50_median']} ms, p99 max {s['latency_ms_p99_max']} ms")
    return 0
