"""The ``dacsac`` command: one argparse front end over the project's subcommands.

Each subcommand lives in its own module exposing ``add_arguments(parser)`` and
``main(args) -> int``. ``main`` imports only the module of the command it runs (its real ``--help``
included); the others are listed by name and help line. Most modules import torch (seconds of CPU a
process), which ``dacsac ros-train``, ``collect``, ``record`` and ``bench drone`` themselves do not
need (their nodes are processes of their own). ``build_parser()`` with no selection imports them all.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

# (name, module, one-line help). ``bench`` groups its own sub-subcommands below.
COMMANDS: list[tuple[str, str, str]] = [
    ("train", "dacsac_trainer.train", "train DAC-SAC in-process (no ROS) on one or more worlds"),
    ("study", "dacsac_trainer.study", "DAC-SAC vs its ablations at an equal budget over seeds (Figs 15-19)"),
    ("eval", "dacsac_trainer.evaluate", "fly a checkpoint deterministically and report success rates"),
    ("robustness", "dacsac_trainer.robustness",
     "the sim-to-real table: actors x perturbations x worlds, each cell a dacsac eval run"),
    ("info", "dacsac_trainer.info", "show versions, paths and the ROS discovery setting"),
    ("ros-train", "dacsac_trainer.launcher", "train over the ROS 2 nodes (sim, policy, trainer processes)"),
    ("ros-train-seeds", "dacsac_trainer.launcher.seeds",
     "ros-train once per seed: success, wall time and evaluation curves over seeds"),
    ("record", "dacsac_trainer.bags.recorder", "record the dacsac topics into a rosbag2 (MCAP) bag"),
    ("collect", "dacsac_trainer.bags.collect", "fly N episodes (trained, noisy or random) and record a bag"),
    ("train-offline", "dacsac_trainer.bags.offline", "train DAC-SAC from recorded bags alone (SAC + BC)"),
    ("bag", "dacsac_trainer.bags.tools", "bag info | reindex | export: what a bag holds, repair, arrays"),
    ("fly-mavlink", "dacsac_drone.fly", "fly the real-drone chain over MAVLink in a simulated world"),
]

BENCH_COMMANDS: list[tuple[str, str, str]] = [
    ("learner", "dacsac_trainer.bench_learner", "SAC updates/s and actor inference latency p50/p99"),
    ("collect", "dacsac_trainer.bench_collect",
     "the training loop, one drone vs N side by side: collection steps/s, updates/s"),
    ("sim", "uav_sim.bench", "depth frames/s of both backends and env steps/s, single and batched"),
    ("ros", "dacsac_trainer.bench_ros", "ROS 2 loop (sim, policy, trainer processes) vs in-process steps/s"),
    ("multihost", "dacsac_trainer.bench_multihost",
     "training farm across network-namespace hosts: steps/s with 1, 2, ... remote simulators (root)"),
    ("bags", "dacsac_trainer.bags.bench", "bag read throughput (MB/s, transitions/s) on a 1 GB bag"),
    ("drone", "dacsac_trainer.bench_drone", "flight profile vs a best-effort 640x480 camera: latency"),
]


def _add_module_command(
    subparsers: argparse._SubParsersAction, name: str, module: str, help_text: str, load: bool = True
) -> None:
    if not load:  # listed by name and help line only (main never lets such a parser read a command)
        subparsers.add_parser(name, help=help_text, description=help_text)
        return
    mod = importlib.import_module(module)
    parser = subparsers.add_parser(name, help=help_text, description=(mod.__doc__ or help_text).strip())
    mod.add_arguments(parser)
    parser.set_defaults(_entry=mod.main)


def named_command(argv: Sequence[str]) -> tuple[str, ...]:
    """The (sub)command names ``argv`` selects, as argparse will read them: the first argument that is
    not an option (the ``dacsac`` and ``bench`` parsers have no option but -h, which takes no value),
    then, after ``bench``, the next one. () when none is named."""
    names: list[str] = []
    for arg in argv:
        if arg.startswith("-"):
            continue
        names.append(arg)
        if arg != "bench" or len(names) == 2:
            break
    return tuple(names)


def build_parser(only: tuple[str, ...] | None = None) -> argparse.ArgumentParser:
    """The ``dacsac`` parser with every subcommand registered; ``only`` (from ``named_command``): import
    and register in full only that command's module, the others by name and help line."""
    parser = argparse.ArgumentParser(
        prog="dacsac",
        description="DAC-SAC depth-image obstacle avoidance for multirotor UAVs: train, evaluate, benchmark.",
    )
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, module, help_text in COMMANDS:
        _add_module_command(subparsers, name, module, help_text, only is None or only == (name,))
    if BENCH_COMMANDS:
        bench = subparsers.add_parser("bench", help="speed benchmarks, printed and written as JSON")
        bench_sub = bench.add_subparsers(dest="bench_command", metavar="WHAT", required=True)
        for name, module, help_text in BENCH_COMMANDS:
            _add_module_command(bench_sub, name, module, help_text, only is None or only == ("bench", name))
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser(only=named_command(argv))
    args = parser.parse_args(argv)
    entry = getattr(args, "_entry", None)
    if entry is None:
        parser.print_help()
        return 2
    return int(entry(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
