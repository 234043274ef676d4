"""``dacsac collect``: fly N episodes with a trained, noisy or random policy over the ROS 2 nodes and record
them into a rosbag2 (MCAP) bag, the raw material of offline training (docs/offline.md).

Processes, started and stopped by ``dacsac_trainer.launcher.supervise`` like ``dacsac ros-train``'s:
the recorder (``bag_recorder``), and per simulator namespace ``/simK`` a ``sim_node`` and, with
``--policy CKPT``, a ``policy_node`` loading the checkpoint whose output is remapped to
``policy/cmd_vel``. This process is the trainer-free episode driver: it calls each simulator's ``reset``
when an episode has ended (until N episodes have ended in all), and publishes ``cmd_vel`` (stamped
with the observation it answers, as the policy does) for every step:

- ``--policy CKPT``: the policy's command, plus ``--noise STD`` Gaussian noise in normalised action
  units (clipped to the bounds); ``--stochastic`` makes the policy node sample (``deterministic:=false``);
- ``--policy random``, and a ``--random-share`` of the episodes with a checkpoint: uniform random actions.

The bag then holds exactly what a trainer would see (the recorded ``cmd_vel`` is the applied command).
Nothing is driven before the recorder has matched the publishers of every simulator topic a rebuild needs
and this process's ``cmd_vel`` (its ``matched`` events), and only the episodes the resets started are
answered: a simulator's own episode 0, which it republishes while it waits for its first reset, never
gets a command (a reading without ``step_info`` then cannot take it for the start of the first episode).
Logs go to ``BAG.logs/``; ``BAG.logs/collect.json`` lists every episode (namespace, id, mode, steps,
outcome, reward).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Any

from dacsac_ros.domains import StackDomain, add_domain_argument, enter_domain

from dacsac_trainer.bags.collector import Collector
from dacsac_trainer.bags.recorder import RECORDER_PREFIX
from dacsac_trainer.bags.types import WRITER_SETTLE_S
from dacsac_trainer.bags.writer import COMPRESSIONS
from dacsac_trainer.launcher.config import (
    ProcessSpec,
    load_stack_yaml,
    recorder_spec,
    sim_parameters_from_train_config,
)
from dacsac_trainer.launcher.supervise import Supervisor, child_environment

DEFAULT_STACK = Path(__file__).resolve().parents[2] / "config" / "make_train.yaml"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--policy", required=True, help="checkpoint (.pt / .safetensors) or 'random'")
    parser.add_argument("--bag", type=Path, required=True, help="bag folder to create")
    parser.add_argument("--episodes", type=int, default=20, help="episodes to fly in all (default 20)")
    parser.add_argument("--world", default="env1", help="world of every episode (default env1)")
    parser.add_argument("--order", default="", help="obstacle order")
    parser.add_argument("--num-sims", type=int, default=1, help="simulators /sim0../simK-1")
    parser.add_argument(
        "--noise",
        type=float,
        default=0.0,
        help="Gaussian action noise, std in normalised units (fraction of half the range)",
    )
    parser.add_argument(
        "--stochastic", action="store_true", help="policy node samples (deterministic:=false)"
    )
    parser.add_argument(
        "--random-share",
        type=float,
        default=0.0,
        help="share of episodes flown with uniform random actions (with a checkpoint)",
    )
    parser.add_argument(
        "--config",
        type=Path,
        default=DEFAULT_STACK,
        help="stack YAML for the node parameters (default make_train.yaml)",
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--max-file-mb", type=float, default=0.0, help="split bag files at this size")
    parser.add_argument("--compression", choices=COMPRESSIONS, default="none")
    parser.add_argument("--max-wall-s", type=float, default=0.0, help="stop after this long (0 = no limit)")
    parser.add_argument("--startup-timeout", type=float, default=60.0)
    parser.add_argument("-v", "--verbose", action="store_true", help="echo the nodes' output")
    add_domain_argument(parser)


def main(args: argparse.Namespace) -> int:
    bag: Path = args.bag
    if bag.exists():
        print(f"collect: {bag} exists already; not overwriting", file=sys.stderr)
        return 2
    if args.policy != "random" and not Path(args.policy).is_file():
        print(f"collect: checkpoint {args.policy} not found", file=sys.stderr)
        return 2
    with contextlib.ExitStack() as stack:
        domain = enter_domain(stack, "collect", args.domain_id)
        return 2 if domain is None else _collect(args, domain)


def _collect(args: argparse.Namespace, domain: StackDomain) -> int:
    """collect's run, with every process (the recorder, simulators, policy nodes and this one's
    collector node) on ``domain``."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    bag: Path = args.bag
    random_policy = args.policy == "random"
    namespaces = [f"sim{k}" for k in range(max(1, args.num_sims))]
    config = args.config.resolve()
    stack = load_stack_yaml(config)
    sim_extra = sim_parameters_from_train_config(
        stack.get("train_config", "") and str(config.parent / stack["train_config"])
    )
    logs = bag.with_name(bag.name + ".logs")
    env = child_environment(domain=domain)
    ready = threading.Event()
    closed: dict[str, Any] = {}
    matched: dict[str, dict[str, int]] = {"publishers": {}}  # the recorder's last matched event

    def on_line(child: Any, line: str) -> None:
        if child.spec.name == "recorder" and line.startswith(RECORDER_PREFIX):
            data = json.loads(line[len(RECORDER_PREFIX) :])
            if data.get("event") == "ready":
                ready.set()
            elif data.get("event") == "matched":
                matched["publishers"] = dict(data.get("publishers", {}))
            elif data.get("event") == "closed":
                closed.update(data)

    sup = Supervisor(logs, env, echo=sys.stderr if args.verbose else None, on_line=on_line)
    stop = {"sig": None}

    def handle(signum: int, _frame: Any) -> None:
        stop["sig"] = signum

    old = {s: signal.signal(s, handle) for s in (signal.SIGINT, signal.SIGTERM)}
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO, domain_id=domain.domain_id)
    node = rclpy.create_node("collector")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    started = time.monotonic()
    reason, code = "done", 0
    col = None
    try:
        recorder = sup.start(recorder_spec(bag, namespaces, args.max_file_mb, args.compression))
        deadline = time.monotonic() + args.startup_timeout
        while not ready.is_set():
            if recorder.poll() is not None or time.monotonic() > deadline or stop["sig"]:
                raise RuntimeError("the recorder did not start:\n" + "\n".join(recorder.tail[-10:]))
            time.sleep(0.05)
        col = Collector(
            node,
            namespaces,
            args.episodes,
            relay=not random_policy,
            noise=args.noise,
            random_share=args.random_share,
            seed=args.seed,
            world=args.world,
            order=args.order,
        )
        for k, ns in enumerate(namespaces):
            sup.start(
                ProcessSpec(
                    f"sim{k}",
                    "uav_sim",
                    "sim_node",
                    namespace=ns,
                    params_files=[config],
                    parameters={
                        "world": args.world,
                        "seed": args.seed + 1000 * k,
                        **sim_extra,
                        "auto_reset": False,
                    },
                )
            )
            if not random_policy:
                sup.start(
                    ProcessSpec(
                        f"policy{k}",
                        "dacsac_policy",
                        "policy_node",
                        namespace=ns,
                        params_files=[config],
                        remaps={"cmd_vel": "policy/cmd_vel"},
                        parameters={
                            "checkpoint": str(Path(args.policy).resolve()),
                            "deterministic": not args.stochastic,
                            "seed": args.seed + 1000 * k + 1,
                        },
                    )
                )
        while not col.ready():
            if time.monotonic() > deadline or stop["sig"]:
                raise RuntimeError("the simulators (reset, step_info) or policy nodes did not come up")
            executor.spin_once(timeout_sec=0.05)
        # Nothing is driven until the recorder hears every simulator and our commands: what is
        # published before its subscriptions match is not in the bag (discovery is slow on a busy host).
        while missing := col.unrecorded(matched["publishers"]):
            if time.monotonic() > deadline or stop["sig"] or recorder.poll() is not None:
                raise RuntimeError("the recorder did not match the publishers of " + ", ".join(missing))
            executor.spin_once(timeout_sec=0.05)
        # The matched event is the recorder's (reader) side; give the writers their moment (types.py).
        settle = time.monotonic() + WRITER_SETTLE_S
        while time.monotonic() < settle:
            executor.spin_once(timeout_sec=0.05)
        for d in col.sims.values():
            col.start_next(d)
        last = time.monotonic()
        while not col.all_done:
            if stop["sig"]:
                reason, code = f"stopped by {signal.Signals(stop['sig']).name}", 130
                break
            if args.max_wall_s and time.monotonic() - started > args.max_wall_s:
                reason, code = "wall-clock limit", 1
                break
            dead = sup.exited()
            if dead:
                reason, code = f"{dead[0].spec.name} exited (code {dead[0].poll()})", 1
                print("\n".join(dead[0].tail[-15:]), file=sys.stderr)
                break
            executor.spin_once(timeout_sec=0.05)
            col.check_resets(time.monotonic())
            if col.failure:
                raise RuntimeError(col.failure)
            if time.monotonic() - last > 10:
                last = time.monotonic()
                print(f"collect: {len(col.done)}/{args.episodes} episodes", file=sys.stderr, flush=True)
        # let the last messages reach the recorder, then stop it first: it closes the bag
        t_end = time.monotonic() + 1.0
        while time.monotonic() < t_end:
            executor.spin_once(timeout_sec=0.05)
    except RuntimeError as exc:
        reason, code = str(exc), 1
    finally:
        rec = [c for c in sup.children if c.spec.name == "recorder"]
        sup.stop(rec)
        sup.stop([c for c in sup.children if c.spec.name != "recorder"])
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
        for s, h in old.items():
            signal.signal(s, h)
    episodes = col.done if col is not None else []
    outcomes = {0: "running", 1: "collision", 2: "arrived", 3: "height_overrun", 4: "max_steps"}
    for e in episodes:
        e["outcome"] = outcomes.get(e["outcome"], str(e["outcome"]))
    summary = {
        "bag": str(bag),
        "reason": reason,
        "ros_domain": domain.describe(),
        "wall_s": round(time.monotonic() - started, 1),
        "episodes": len(episodes),
        "successes": sum(e["outcome"] == "arrived" for e in episodes),
        "policy": args.policy,
        "noise": args.noise,
        "stochastic": args.stochastic,
        "random_share": args.random_share,
        "recorder": closed,
        "episode_list": episodes,
    }
    logs.mkdir(parents=True, exist_ok=True)
    (logs / "collect.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(
        f"collect: {reason}: {len(episodes)} episodes ({summary['successes']} arrived) into {bag} "
        f"in {summary['wall_s']:.0f} s",
        file=sys.stderr,
    )
    if not closed:
        print("collect: the recorder did not report a clean close (see the logs)", file=sys.stderr)
        code = code or 1
    return code
