"""The layers of the workspace, read from the source (function-level imports included): every module
belongs to one layer, imports only its own layer or lower ones, the ROS-free layers import nothing of
ROS, there is no import circle anywhere, and no module is longer than MAX_LINES.

Layers, lowest first (docs/architecture.md draws them):

0. ``helpers``      ROS-free shared helpers of dacsac_ros: stamps, domains, throttle.
1. ``core``         worlds, physics, depth, reward, networks, algorithms, buffers, the Learner,
                    configs, checkpoints, the MAVLink vehicle and safety rules. No ROS, no bags, no
                    launcher, no experiment.
2. ``experiments``  train, evaluate, study, the core's benchmarks, bag files (reading, writing,
                    offline training): ROS-free, on top of the core.
3. ``ros``          dacsac_ros's rclpy helpers: QoS, parameters, spin, the graph watch.
4. ``adapters``     nodes, the launcher, the recorder, collect, the ROS benches, the bridge.
5. ``cli``          ``dacsac``.

Packages: uav_sim and dacsac_policy know nothing of each other; dacsac_trainer composes them;
dacsac_drone's simulated chain uses dacsac_trainer's process Supervisor (no learning).
"""

from __future__ import annotations

import ast
from fnmatch import fnmatch
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "ros_ws" / "src"
PACKAGES = ("dacsac_ros", "uav_sim", "dacsac_policy", "dacsac_trainer", "dacsac_drone")
LAYERS = ("helpers", "core", "experiments", "ros", "adapters", "cli")
ROS_FREE = ("helpers", "core", "experiments")
MAX_LINES = 450
# Nodes that are thin adapters over ROS-free classes (issue 17): DDS plumbing only, at most this long.
THIN_NODES = ("dacsac_trainer.trainer_node", "dacsac_policy.policy_node")
MAX_NODE_LINES = 300

# (module pattern, layer): the first match wins.
PLACES: list[tuple[str, str]] = [
    ("dacsac_ros.stamps", "helpers"),
    ("dacsac_ros.domains", "helpers"),
    ("dacsac_ros.throttle", "helpers"),
    ("dacsac_ros", "ros"),
    ("dacsac_ros.*", "ros"),
    ("*_node", "adapters"),
    ("uav_sim.ros_io", "adapters"),
    ("uav_sim.bench", "experiments"),
    ("uav_sim", "core"),
    ("uav_sim.*", "core"),
    ("dacsac_policy.node_params", "adapters"),
    ("dacsac_policy", "core"),
    ("dacsac_policy.*", "core"),
    ("dacsac_trainer.cli", "cli"),
    ("dacsac_trainer.launcher", "adapters"),
    ("dacsac_trainer.launcher.*", "adapters"),
    ("dacsac_trainer.bags.recorder", "adapters"),
    ("dacsac_trainer.bags.collect", "adapters"),
    ("dacsac_trainer.bags.collector", "adapters"),
    ("dacsac_trainer.bench_ros", "adapters"),
    ("dacsac_trainer.bench_multihost", "adapters"),
    ("dacsac_trainer.bench_drone", "adapters"),
    ("dacsac_trainer.info", "adapters"),
    ("dacsac_trainer.sim_link", "adapters"),
    ("dacsac_trainer.trainer_params", "adapters"),
    ("dacsac_trainer.bags", "experiments"),
    ("dacsac_trainer.bags.*", "experiments"),
    ("dacsac_trainer.train", "experiments"),
    ("dacsac_trainer.evaluate", "experiments"),
    ("dacsac_trainer.parallel_eval", "experiments"),
    ("dacsac_trainer.vector_collect", "experiments"),
    ("dacsac_trainer.bench_collect", "experiments"),
    ("dacsac_trainer.robustness", "experiments"),
    ("dacsac_trainer.study", "experiments"),
    ("dacsac_trainer.bench_learner", "experiments"),
    ("dacsac_trainer.rollout", "experiments"),
    ("dacsac_trainer.run", "experiments"),
    ("dacsac_trainer.trainer_report", "experiments"),
    ("dacsac_trainer.schedule", "experiments"),
    ("dacsac_trainer", "core"),
    ("dacsac_trainer.*", "core"),
    ("dacsac_drone.mavlink_bridge", "adapters"),
    ("dacsac_drone.fly", "adapters"),
    ("dacsac_drone.chain", "adapters"),
    ("dacsac_drone.ros_io", "adapters"),
    ("dacsac_drone", "core"),
    ("dacsac_drone.*", "core"),
]
# What each package may import of the others (its own modules always).
PACKAGE_DEPS = {
    "dacsac_ros": set(),
    "uav_sim": {"dacsac_ros"},
    "dacsac_policy": {"dacsac_ros"},
    "dacsac_trainer": {"dacsac_ros", "uav_sim", "dacsac_policy"},
    # the simulated chain (fly-mavlink) starts its processes with dacsac_trainer's Supervisor
    "dacsac_drone": {"dacsac_ros", "uav_sim", "dacsac_policy", "dacsac_trainer"},
}
# Top-level names of ROS client libraries and message packages.
# (ament_index_python is not one: it only reads the ament index on disk, as bags.types does to find the
# installed .msg files.)
ROS_ROOTS = {"rclpy", "rosidl_runtime_py", "launch", "launch_ros", "dacsac_interfaces", "builtin_interfaces",
             "rcl_interfaces", "rosgraph_msgs", "std_srvs", "diagnostic_msgs"}


def _is_ros(name: str) -> bool:
    root = name.split(".")[0]
    return root in ROS_ROOTS or root.endswith("_msgs")


def _modules() -> dict[str, Path]:
    mods = {}
    for package in PACKAGES:
        root = SRC / package / package
        for path in root.rglob("*.py"):
            parts = list(path.relative_to(root.parent).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            mods[".".join(parts)] = path
    return mods


MODULES = _modules()


def layer_of(module: str) -> str:
    for pattern, layer in PLACES:
        if fnmatch(module, pattern):
            return layer
    raise LookupError(module)


def imports_of(module: str) -> tuple[set[str], set[str]]:
    """(dacsac modules, other top-level names) that ``module`` imports anywhere in its file."""
    path = MODULES[module]
    is_pkg = path.name == "__init__.py"
    own, other = set(), set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = module.split(".")[: len(module.split(".")) - node.level + (1 if is_pkg else 0)]
                base = ".".join(parts + ([base] if base else []))
            names = [base] + [f"{base}.{a.name}" for a in node.names]
        for name in names:
            target = name
            while target and target not in MODULES:
                target = target.rpartition(".")[0]
            if target:
                if target != module:
                    own.add(target)
            elif name.split(".")[0] not in {p for p in PACKAGES}:
                other.add(name.split(".")[0])
    return own, other


def test_every_module_has_a_layer() -> None:
    unplaced = []
    for module in MODULES:
        try:
            layer_of(module)
        except LookupError:
            unplaced.append(module)
    assert not unplaced, f"modules with no layer (add them to PLACES): {unplaced}"


@pytest.mark.parametrize("module", sorted(MODULES))
def test_imports_run_down_the_layers(module: str) -> None:
    mine = layer_of(module)
    own, other = imports_of(module)
    package = module.split(".")[0]
    upward = [t for t in own if LAYERS.index(layer_of(t)) > LAYERS.index(mine)]
    assert not upward, f"{module} ({mine}) imports higher layers: {[(t, layer_of(t)) for t in upward]}"
    foreign = [t for t in own if t.split(".")[0] != package and t.split(".")[0] not in PACKAGE_DEPS[package]]
    assert not foreign, f"{module}: package {package} may not import {foreign}"
    if mine in ROS_FREE:
        ros = sorted(n for n in other if _is_ros(n))
        assert not ros, f"{module} ({mine}) is ROS-free but imports {ros}"


def test_no_import_circle() -> None:
    graph = {m: imports_of(m)[0] for m in MODULES}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    circles: list[list[str]] = []

    def visit(v: str) -> None:  # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                circles.append(sorted(comp))

    for v in graph:
        if v not in index:
            visit(v)
    assert not circles, f"import circles: {circles}"


def test_the_checker_sees_what_it_must() -> None:
    """The rules above catch what they are for: an upward import, a ROS import in the core, a package
    dependency the table does not allow (checked on known modules, so the test cannot pass empty)."""
    assert layer_of("dacsac_trainer.trainer_node") == "adapters"
    assert layer_of("dacsac_trainer.learner") == "core"
    own, other = imports_of("dacsac_trainer.trainer_node")
    assert "dacsac_trainer.run" in own and "rclpy" in other
    assert _is_ros("sensor_msgs") and _is_ros("rclpy") and not _is_ros("numpy")
    assert "dacsac_policy.networks" in imports_of("dacsac_trainer.critic")[0]
    assert len(MODULES) > 80


@pytest.mark.parametrize("module", sorted(MODULES))
def test_no_module_is_too_long(module: str) -> None:
    lines = len(MODULES[module].read_text().splitlines())
    assert lines <= MAX_LINES, f"{module}: {lines} lines (at most {MAX_LINES}: split it by what it holds)"


@pytest.mark.parametrize("module", THIN_NODES)
def test_thin_nodes_stay_thin(module: str) -> None:
    lines = len(MODULES[module].read_text().splitlines())
    assert lines <= MAX_NODE_LINES, (f"{module}: {lines} lines (at most {MAX_NODE_LINES}: move what "
                                     "touches no ROS symbol into its ROS-free module)")
