"""Show the versions, install paths and ROS 2 discovery settings this shell would use."""

from __future__ import annotations

import argparse
import importlib
import json
import os
import platform


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of lines")


def _version(module: str) -> str:
    try:
        mod = importlib.import_module(module)
    except ImportError as exc:  # reported, not raised: info is a diagnostic command
        return f"missing ({exc})"
    return str(getattr(mod, "__version__", "installed"))


def collect() -> dict[str, str]:
    """Return the facts printed by ``dacsac info`` as strings."""
    facts = {
        "python": platform.python_version(),
        "platform": platform.platform(),
        "cpu_count": str(os.cpu_count()),
    }
    for module in ("numpy", "torch", "pybullet", "gymnasium", "rclpy", "dacsac_interfaces"):
        facts[module] = _version(module)
    for var in ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_DOMAIN_ID", "RMW_IMPLEMENTATION", "AMENT_PREFIX_PATH"):
        facts[var] = os.environ.get(var, "(unset)")
    return facts


def main(args: argparse.Namespace) -> int:
    facts = collect()
    if args.json:
        print(json.dumps(facts, indent=2))
    else:
        width = max(len(k) for k in facts)
        for key, value in facts.items():
            print(f"{key:<{width}}  {value}")
    return 0
