"""``dacsac ros-train`` options: the stack YAML's launcher section merged with the command line, and the
node processes of one run (their namespaces, parameter files and ``-p`` overrides)."""

from __future__ import annotations

import argparse
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

STACK_KEY = "/dacsac_stack"  # the launcher's own section in a stack YAML file (ignored by the nodes)
DISCOVERY_RANGES = ("LOCALHOST", "SUBNET", "OFF", "SYSTEM_DEFAULT")
_HERE = Path(__file__).resolve()  # <repo>/ros_ws/src/dacsac_trainer/dacsac_trainer/launcher/config.py
REPO_ROOT = _HERE.parents[5] if len(_HERE.parents) > 5 else Path.cwd()


def discovery_range(requested: str | None = None) -> str:
    """The discovery range children get: LOCALHOST unless explicitly opted in."""
    value = (requested or os.environ.get("DACSAC_DISCOVERY_RANGE") or "LOCALHOST").upper()
    if value not in DISCOVERY_RANGES:
        raise ValueError(f"discovery range {value!r} is not one of {DISCOVERY_RANGES}")
    return value


def find_executable(package: str, executable: str) -> Path:
    """Locate ``lib/<package>/<executable>`` the way ``ros2 run`` does (AMENT_PREFIX_PATH), then the repo."""
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    prefixes.append(str(REPO_ROOT / "ros_ws" / "install" / package))
    for prefix in prefixes:
        path = Path(prefix) / "lib" / package / executable
        if path.is_file() and os.access(path, os.X_OK):
            return path
    raise FileNotFoundError(
        f"executable {package}/{executable} not found under AMENT_PREFIX_PATH or ros_ws/install; "
        "run 'make setup' and 'source env.sh'"
    )


def format_param(value: Any) -> str:
    """A parameter value as ``-p name:=value`` expects it (YAML syntax)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, list | tuple):
        return "[" + ", ".join(format_param(v) for v in value) + "]"
    if isinstance(value, str):
        return json.dumps(value)  # a quoted YAML string: "5" stays a string
    return str(value)


TRAINER_START_SERVICE = "/trainer_node/start"  # trainer_node's ~/start (wait_for_start), as launched here


@dataclass
class ProcessSpec:
    """One node process: ``<exe> --ros-args -r __ns:=<ns> -r __node:=<name> --params-file ... -p ...``."""

    name: str  # label in logs and the progress display
    package: str
    executable: str
    namespace: str = ""
    node_name: str | None = None
    params_files: list[Path] = field(default_factory=list)
    parameters: dict[str, Any] = field(default_factory=dict)
    remaps: dict[str, str] = field(default_factory=dict)
    role: str = "node"  # "trainer" is the one whose exit ends the run
    stop_grace_s: float = 5.0
    wrapper: list[str] = field(default_factory=list)  # runs the node, e.g. ip netns exec <host> (hosts.py)

    def argv(self, executable_path: Path | None = None) -> list[str]:
        exe = executable_path or find_executable(self.package, self.executable)
        cmd = [*self.wrapper, str(exe), "--ros-args"]
        if self.namespace:
            cmd += ["-r", f"__ns:=/{self.namespace.strip('/')}"]
        if self.node_name:
            cmd += ["-r", f"__node:={self.node_name}"]
        for src, dst in self.remaps.items():
            cmd += ["-r", f"{src}:={dst}"]
        for path in self.params_files:
            cmd += ["--params-file", str(path)]
        for key, value in self.parameters.items():
            cmd += ["-p", f"{key}:={format_param(value)}"]
        return cmd


@dataclass
class StackOptions:
    """What ``dacsac ros-train`` runs; read from a stack YAML and the command line."""

    config_path: Path | None = None  # the stack YAML (also the ROS params file for every node)
    world: str = "env1"
    episodes: int = 100
    num_sims: int = 1
    out_dir: Path = Path("runs/ros-train")
    seed: int = 0
    train_config: str = ""  # learner config YAML (dacsac_trainer config format); "" = built-in defaults
    action_mode: str = ""  # continuous | discrete (SAC-Discrete) | classified, over ROS; "" = the config's
    eval_rounds: int = 50
    eval_world: str = "env1"
    eval_final: bool = False  # also evaluate the final checkpoint when a best.pt exists
    resume: bool = False
    discovery: str | None = None
    domain_id: int | None = None
    trainer_stop_grace_s: float = 60.0
    startup_timeout_s: float = 120.0
    max_wall_s: float = 0.0  # 0 = no limit (a hard stop of the whole stack)
    time_budget_s: float = 0.0  # trainer_node time_budget_s: no episode starts after it (0 = none)
    echo: bool = False
    child_env: dict[str, str] = field(default_factory=dict)  # added to every child's environment
    progress: bool = True
    report: bool = True
    sim_parameters: dict[str, Any] = field(default_factory=dict)
    policy_parameters: dict[str, Any] = field(default_factory=dict)
    trainer_parameters: dict[str, Any] = field(default_factory=dict)

    @property
    def namespaces(self) -> list[str]:
        return [f"sim{k}" for k in range(self.num_sims)]


def load_stack_yaml(path: Path) -> dict[str, Any]:
    """The launcher's section (``/dacsac_stack: ros__parameters:``) of a stack YAML file."""
    with Path(path).open() as fh:
        data = yaml.safe_load(fh) or {}
    if not isinstance(data, dict):
        raise ValueError(f"{path}: top level must be a mapping")
    section = data.get(STACK_KEY, {}) or {}
    params = section.get("ros__parameters", {}) if isinstance(section, dict) else {}
    if not isinstance(params, dict):
        raise ValueError(f"{path}: {STACK_KEY}.ros__parameters must be a mapping")
    return params


def resolve_config_path(value: str, relative_to: Path | None) -> str:
    """A path written in a stack YAML: absolute, or relative to that file, or as given."""
    if not value:
        return value
    path = Path(value)
    if not path.is_absolute() and relative_to is not None and (relative_to.parent / path).exists():
        path = relative_to.parent / path
    return str(path.resolve()) if path.exists() else value


def options_from_args(args: argparse.Namespace) -> StackOptions:
    opts = StackOptions()
    config_path = Path(args.config).resolve() if getattr(args, "config", None) else None
    if config_path is not None:
        opts.config_path = config_path
        for key, value in load_stack_yaml(config_path).items():
            if key == "out_dir":
                opts.out_dir = Path(value)
            elif hasattr(opts, key) and key not in ("config_path",):
                setattr(opts, key, value)
            else:
                raise ValueError(f"{config_path}: unknown {STACK_KEY} parameter {key!r}")
        opts.train_config = resolve_config_path(opts.train_config, config_path)
    for key in ("world", "episodes", "num_sims", "seed", "eval_rounds", "discovery", "domain_id",
                "max_wall_s", "time_budget_s", "action_mode", "eval_final"):
        value = getattr(args, key, None)
        if value is not None:
            setattr(opts, key, value)
    if getattr(args, "out", None):
        opts.out_dir = Path(args.out)
    if getattr(args, "train_config", None):
        opts.train_config = str(Path(args.train_config).resolve())
    opts.resume = bool(getattr(args, "resume", False) or opts.resume)
    opts.echo = bool(getattr(args, "verbose", False) or opts.echo)
    if getattr(args, "no_report", False):
        opts.report = False
    if getattr(args, "no_progress", False):
        opts.progress = False
    if opts.action_mode not in ("", "continuous", "discrete", "classified"):
        raise ValueError(f"action_mode must be continuous, discrete or classified, got {opts.action_mode!r}")
    if opts.num_sims < 1:
        raise ValueError("--num-sims must be at least 1")
    if opts.episodes < 1:
        raise ValueError("--episodes must be at least 1")
    opts.discovery = discovery_range(opts.discovery)
    return opts


# Simulator parameters that mirror uav_sim EnvConfig fields of the learner config's ``env`` section.
SIM_ENV_KEYS = ("image_width", "image_height", "hfov_deg", "max_range", "camera", "renderer",
                "control_period", "max_steps")


def sim_parameters_from_train_config(path: str) -> dict[str, Any]:
    """The simulator parameters a learner config fixes (its ``env`` section), so that the simulator
    renders what the learner was configured for, as ``dacsac train`` would."""
    from dacsac_trainer.config import load_config  # deferred: pulls in torch

    env = load_config(path or None).env or {}
    # a camera mapping cannot be a ROS parameter: only a preset name or a YAML path travels
    return {k: env[k] for k in SIM_ENV_KEYS if k in env and (k != "camera" or isinstance(env[k], str))}


def build_specs(opts: StackOptions) -> list[ProcessSpec]:
    """The processes of one training run: N simulators, N policy nodes, one trainer."""
    params_files = [opts.config_path] if opts.config_path is not None else []
    out = opts.out_dir.resolve()
    specs: list[ProcessSpec] = []
    from_learner = sim_parameters_from_train_config(opts.train_config)
    for k, ns in enumerate(opts.namespaces):
        sim_params = {"world": opts.world, "seed": int(opts.seed) + 1000 * k, **from_learner,
                      **opts.sim_parameters}
        specs.append(ProcessSpec(f"sim{k}", "uav_sim", "sim_node", namespace=ns, params_files=params_files,
                                 parameters=sim_params))
        specs.append(ProcessSpec(f"policy{k}", "dacsac_policy", "policy_node", namespace=ns,
                                 params_files=params_files,
                                 parameters={"seed": int(opts.seed) + 1000 * k + 1,
                                             **opts.policy_parameters}))
    trainer_params: dict[str, Any] = {
        "namespaces": opts.namespaces,
        "episodes": int(opts.episodes),
        "checkpoint_dir": str(out),
        "resume": bool(opts.resume),
        "seed": int(opts.seed),
        "world": opts.world,
        "time_budget_s": float(opts.time_budget_s),
        **opts.trainer_parameters,
    }
    if opts.train_config:
        trainer_params["config"] = str(opts.train_config)
    if opts.action_mode:
        trainer_params["action_mode"] = opts.action_mode
    specs.append(ProcessSpec("trainer", "dacsac_trainer", "trainer_node", params_files=params_files,
                             parameters=trainer_params, role="trainer",
                             stop_grace_s=opts.trainer_stop_grace_s))
    return specs


def recorder_spec(
    bag: Path,
    namespaces: list[str],
    max_file_mb: float = 0.0,
    compression: str = "none",
    weights: str = "marker",
    start_service: str = "",
) -> ProcessSpec:
    """The ``bag_recorder`` process (``ros-train --record`` and ``collect``). ``start_service``: a
    std_srvs/Trigger it calls once it hears every simulator (a trainer_node with wait_for_start)."""
    return ProcessSpec(
        "recorder",
        "dacsac_trainer",
        "bag_recorder",
        parameters={
            "out": str(Path(bag).resolve()),
            "namespaces": list(namespaces),
            "max_file_bytes": int(max_file_mb * 1e6),
            "compression": compression,
            "weights": weights,
            "start_service": start_service,
        },
        stop_grace_s=20.0,
    )
