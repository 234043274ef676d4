"""Benchmark the training farm across hosts: env steps/s with 1, 2, ... remote simulators.

Each simulator and its policy node run on a host of their own and the trainer on another: network
namespaces on one private switch (``launcher.hosts``), the multi-host recipe of docs/ros.md (one
ROS_DOMAIN_ID, SUBNET discovery, ``config/fastdds_multihost.xml``). For reference the same stack runs
once on this machine's own network (localhost discovery, default transports, ``bench ros``'s loop).
The rate is ``bench ros``'s: learned steps over the wall time from the first episode's start to the
last one's end. Every row also gives the bytes that crossed the trainer host's wire.

All hosts share this machine's CPU cores, so a row with more simulators than free cores measures
contention, not scale-out; the JSON records the core count and load. Needs root and iproute2.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import tempfile
from pathlib import Path
from typing import Any

from dacsac_ros.domains import announce_domain

from dacsac_trainer.bench_ros import add_loop_arguments, loop_rate, run_ros, stack_yaml, write_learner_yaml
from dacsac_trainer.json_out import emit_json
from dacsac_trainer.launcher.config import StackOptions, build_specs
from dacsac_trainer.launcher.hosts import VirtualHosts
from dacsac_trainer.launcher.supervise import run_stack

REPO_ROOT = Path(__file__).resolve().parents[4]
PROFILE = REPO_ROOT / "ros_ws" / "src" / "dacsac_bringup" / "config" / "fastdds_multihost.xml"


def run_farm(learner: Path, world: str, episodes: int, seed: int, max_steps: int, image: int,
             num_sims: int, out: Path, domain_id: int) -> dict[str, Any]:
    """One run with ``num_sims`` simulator hosts and a trainer host."""
    if not PROFILE.is_file():
        raise FileNotFoundError(f"the farm's Fast DDS profile {PROFILE} is missing")
    names = ["trainer", *(f"sim{k}" for k in range(num_sims))]
    opts = StackOptions(config_path=stack_yaml(out, world, episodes, num_sims, max_steps, image),
                        world=world, episodes=episodes, num_sims=num_sims, out_dir=out, seed=seed,
                        train_config=str(learner), eval_rounds=0, report=False, progress=False,
                        domain_id=domain_id, discovery="SUBNET",
                        child_env={"FASTRTPS_DEFAULT_PROFILES_FILE": str(PROFILE)})
    with VirtualHosts(names) as hosts:
        specs = build_specs(opts)
        for spec in specs:  # simulator K and its policy node (ROS namespace simK) on host simK
            spec.wrapper = hosts.wrap(spec.namespace or "trainer", [])
        result = run_stack(opts, specs, announce=lambda d: announce_domain("bench multihost", d))
        received, sent = hosts.traffic("trainer")
    return {**loop_rate(out, episodes, result), "num_sims": num_sims, "hosts": len(names),
            "trainer_wire_bytes": {"received": received, "sent": sent}}


def run(sims: list[int], world: str = "env1", episodes: int = 20, max_steps: int = 100, image: int = 32,
        seed: int = 0, config: str | None = None, learn: bool = False, out: Path | None = None,
        domain_id: int = 0, local: bool = True, repeat: int = 1) -> dict[str, Any]:
    out = Path(out or tempfile.mkdtemp(prefix="dacsac-bench-multihost-"))
    out.mkdir(parents=True, exist_ok=True)
    learner = write_learner_yaml(config, learn, max_steps, image, out / "bench_learner.yaml")
    runs: dict[str, list[dict[str, Any]]] = {}
    for r in range(repeat):  # interleaved, so that a change of load touches every row alike
        if local:
            runs.setdefault("local_1_sim", []).append(
                run_ros(learner, world, episodes, seed + r, max_steps, image, 1, out / f"local_r{r}", None))
        for n in sims:
            runs.setdefault(f"remote_{n}_sims", []).append(
                run_farm(learner, world, episodes * n, seed + r, max_steps, image, n,
                         out / f"remote_{n}_r{r}", domain_id))
    rows = {name: {"median_steps_per_s": statistics.median(x["steps_per_s"] for x in done),
                   "steps_per_s": [x["steps_per_s"] for x in done], "runs": done}
            for name, done in runs.items()}
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    return {
        "benchmark": "ros-farm-across-hosts",
        "world": world, "episodes_per_sim": episodes, "repeat": repeat, "max_steps": max_steps,
        "image": f"{image}x{image}",
        "learning": "config update ratio" if learn else "off (update_ratio 0)",
        "transport": "remote rows: UDPv4 only (fastdds_multihost.xml), SUBNET discovery, one veth per host",
        "rows": rows,
        "machine": {"cpu_count": os.cpu_count(), "platform": platform.platform(),
                    "python": platform.python_version(), "load_average_1_5_15": [round(x, 2) for x in load]},
        "out_dir": str(out),
    }


def _sims(text: str) -> list[int]:
    try:
        values = [int(v) for v in text.split(",") if v.strip()]
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"--sims takes a comma list of counts, e.g. 1,2: {text!r}") from exc
    if not values or any(not 1 <= v <= 16 for v in values):
        raise argparse.ArgumentTypeError(f"--sims counts must be in 1..16, got {text!r}")
    return values


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--sims", type=_sims, default=[1, 2], help="remote simulator counts (default 1,2)")
    add_loop_arguments(parser, "episodes per simulator (default 20)")
    parser.add_argument("--repeat", type=int, default=1, help="runs per row, interleaved (median reported)")
    parser.add_argument("--no-local", dest="local", action="store_false",
                        help="skip the reference run on this machine's own network")
    parser.add_argument("--domain-id", dest="domain_id", type=int, default=0,
                        help="ROS_DOMAIN_ID inside the hosts (default 0; they see no other network)")
    parser.add_argument("--out", type=Path, help="folder for the runs' logs (default: a temp folder)")
    parser.add_argument("--json", type=Path, help="also write the result here")


def main(args: argparse.Namespace) -> int:
    try:
        result = run(args.sims, args.world, args.episodes, args.max_steps, args.image, args.seed, args.config,
                     args.learn, args.out, args.domain_id, args.local, max(1, args.repeat))
    except (RuntimeError, FileNotFoundError, ValueError) as exc:  # HostsUnavailableError is a RuntimeError
        print(f"bench multihost: {exc}")
        return 1
    emit_json(result, args.json)
    return 0
