"""The workspace itself: packages, imports with and without rclpy, colcon build from clean."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
PYTHON_PACKAGES = ("uav_sim", "dacsac_policy", "dacsac_trainer", "dacsac_drone")
# ROS-side packages: every module may import rclpy (what all nodes share: QoS, stamps, params, spin).
ROS_PACKAGES = ("dacsac_ros",)
ALL_PACKAGES = ("dacsac_interfaces", "dacsac_bringup", *ROS_PACKAGES, *PYTHON_PACKAGES)


def _modules(package: str) -> list[str]:
    root = REPO_ROOT / "ros_ws" / "src" / package / package
    names = []
    for path in sorted(root.rglob("*.py")):
        rel = path.relative_to(root.parent).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        names.append(".".join(parts))
    return names


def _is_ros_module(name: str) -> bool:
    """Modules above the ROS-free layers of tests/test_layers.py (nodes, adapters, the CLI)."""
    from test_layers import ROS_FREE, layer_of

    return layer_of(name) not in ROS_FREE


BLOCK_ROS = """
import importlib, importlib.abc, json, sys
class _NoRos(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path, target=None):
        if name.split('.')[0] in ('rclpy', 'dacsac_interfaces', 'sensor_msgs', 'nav_msgs', 'geometry_msgs'):
            raise ImportError('ROS-free module imported ' + name)
        return None
sys.meta_path.insert(0, _NoRos())
failed = {}
for package, names in json.loads(sys.argv[1]).items():
    failed[package] = {}
    for name in names:
        try:
            importlib.import_module(name)
        except Exception as exc:
            failed[package][name] = repr(exc)
print(json.dumps(failed))
"""


@pytest.fixture(scope="module")
def core_imports() -> tuple[dict[str, list[str]], dict[str, dict[str, str]]]:
    """The core modules of each package, and {package: {module: the error of its import}} from one
    process that blocks every ROS import (none can be in it, whichever package's modules come first):
    one process for all the packages, not one each, as most of their cores import torch (~2 s of CPU)."""
    core = {package: [m for m in _modules(package) if not _is_ros_module(m)] for package in PYTHON_PACKAGES}
    out = subprocess.run(
        [sys.executable, "-c", BLOCK_ROS, json.dumps(core)], capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stderr
    return core, json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("package", PYTHON_PACKAGES)
def test_core_modules_import_without_rclpy(package: str, core_imports) -> None:
    core, failed = core_imports
    assert core[package], f"{package} has no core modules"
    assert failed[package] == {}, f"core modules need ROS or fail to import: {failed[package]}"


@pytest.mark.parametrize("package", PYTHON_PACKAGES + ROS_PACKAGES)
def test_node_modules_import_with_rclpy(package: str) -> None:
    import importlib

    import rclpy  # noqa: F401  (the node modules' dependency must be present)

    for name in (m for m in _modules(package) if package in ROS_PACKAGES or _is_ros_module(m)):
        module = importlib.import_module(name)
        if name.endswith("_node"):
            assert callable(getattr(module, "main", None)), f"{name} has no main()"


def test_dacsac_ros_depends_on_no_dacsac_package_and_the_node_packages_on_it() -> None:
    import xml.etree.ElementTree as ET

    def deps(package: str) -> set[str]:
        root = ET.parse(REPO_ROOT / "ros_ws" / "src" / package / "package.xml").getroot()
        return {e.text.strip() for e in root if e.tag.endswith("depend") and e.text}

    assert not {d for d in deps("dacsac_ros") if d.startswith("dacsac")}, deps("dacsac_ros")
    for package in ("uav_sim", "dacsac_policy", "dacsac_trainer", "dacsac_drone"):
        assert "dacsac_ros" in deps(package), f"{package}/package.xml lacks dacsac_ros"


def test_interface_types_import() -> None:
    from dacsac_interfaces.msg import PolicyWeights, StepInfo
    from dacsac_interfaces.srv import Reset

    info = StepInfo(outcome=StepInfo.OUTCOME_ARRIVED, distance_to_goal=1.5)
    assert info.outcome == 2
    assert PolicyWeights().format == ""
    assert Reset.Response().accepted is False


def test_colcon_list_shows_every_package() -> None:
    out = subprocess.run(
        ["colcon", "list", "--names-only"],
        cwd=REPO_ROOT / "ros_ws", capture_output=True, text=True, timeout=60, check=True,
    )
    assert set(out.stdout.split()) >= set(ALL_PACKAGES), out.stdout


@pytest.mark.slow
def test_colcon_build_from_clean(tmp_path: Path) -> None:
    """A build into empty build/ and install/ folders succeeds and installs the executables.

    Every package but dacsac_interfaces is built here from clean (without --symlink-install, unlike
    `make setup`, so a file missing from a package's install rules shows). dacsac_interfaces (CMake,
    rosidl code generation and C compiles: about two thirds of the build's time) comes from the
    workspace's own install, the one `make setup` built; CI builds it from a clean clone every time,
    and its generated Python bindings are checked there."""
    build, install = tmp_path / "build", tmp_path / "install"
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    result = subprocess.run(
        ["colcon", "--log-base", str(tmp_path / "log"), "build", "--build-base", str(build),
         "--install-base", str(install), "--packages-skip", "dacsac_interfaces",
         "--event-handlers", "console_cohesion-", "status-"],
        cwd=REPO_ROOT / "ros_ws", capture_output=True, text=True, timeout=300, env=env,
    )
    assert result.returncode == 0, result.stdout[-4000:] + result.stderr[-4000:]
    for package, exe in (("uav_sim", "sim_node"), ("dacsac_policy", "policy_node"),
                         ("dacsac_trainer", "trainer_node"), ("dacsac_trainer", "dacsac"),
                         ("dacsac_drone", "mavlink_bridge")):
        assert (install / package / "lib" / package / exe).is_file(), f"{package}/{exe} not installed"
    for launch in ("train.launch.py", "fly.launch.py", "fly_drone.launch.py"):
        assert (install / "dacsac_bringup" / "share" / "dacsac_bringup" / "launch" / launch).is_file()
    assert not (install / "dacsac_interfaces").exists()
    generated = list((REPO_ROOT / "ros_ws" / "install" / "dacsac_interfaces").rglob("_step_info.py"))
    assert generated, "StepInfo Python bindings were not generated by make setup's build"
    shutil.rmtree(tmp_path, ignore_errors=True)


def test_dacsac_command_and_subcommand_help(capsys: pytest.CaptureFixture[str]) -> None:
    """The installed console script runs (top-level and one subcommand's help, as processes); every
    subcommand and bench sub-subcommand has a real --help, checked in this process through the same
    parser (a process per subcommand cost ~1.7 s of imports each), the same whether the parser holds
    every command or, as `dacsac` builds it, only the one its command line names."""
    exe = shutil.which("dacsac")
    assert exe, "the dacsac command is not on PATH (make setup installs it into .venv/bin)"
    for argv in ([exe, "--help"], [exe, "bench", "ros", "--help"]):
        result = subprocess.run(argv, capture_output=True, text=True, timeout=60)
        assert result.returncode == 0 and "usage:" in result.stdout, (argv, result.stderr)
    from dacsac_trainer.cli import BENCH_COMMANDS, COMMANDS, build_parser, named_command

    names = [[name] for name, _, _ in COMMANDS] + [["bench", name] for name, _, _ in BENCH_COMMANDS]
    for argv in names:
        helps = []
        # the full parser, and the one `dacsac` builds for this command line (only its module imported)
        for parser in (build_parser(), build_parser(only=named_command([*argv, "--help"]))):
            with pytest.raises(SystemExit) as exit_info:
                parser.parse_args([*argv, "--help"])
            helps.append(capsys.readouterr().out)
            assert exit_info.value.code == 0 and helps[-1].startswith("usage: dacsac " + " ".join(argv)), (
                argv, helps[-1])
        assert helps[0] == helps[1], argv
    assert named_command(["ros-train", "--episodes", "3", "--out", "x"]) == ("ros-train",)
    assert named_command(["bench", "drone", "--rate", "10"]) == ("bench", "drone")
    assert named_command(["bench", "--help"]) == ("bench",) and named_command(["--help"]) == ()


def test_env_sh_keeps_discovery_on_localhost() -> None:
    script = (
        f"unset ROS_AUTOMATIC_DISCOVERY_RANGE; source {REPO_ROOT}/env.sh"
        " && echo $ROS_AUTOMATIC_DISCOVERY_RANGE"
    )
    out = subprocess.run(["bash", "-c", script], capture_output=True, text=True, timeout=60)
    assert out.stdout.strip().splitlines()[-1] == "LOCALHOST", out.stderr


def test_tests_hold_their_ros_domain_through_domain_coordinator() -> None:
    """tests/domains.py: a test's domain is reserved (domain_coordinator's port is bound) for as long as
    the block runs, so no pytest-xdist worker, other test run or dacsac run beside the suite gets it;
    a dacsac command started with that environment takes it as its own."""
    import domains
    from dacsac_ros import domains as stack_domains

    held = stack_domains.is_reserved
    with domains.ros_child_env() as env, domains.ros_child_env() as other:
        domain = int(env["ROS_DOMAIN_ID"])
        assert int(other["ROS_DOMAIN_ID"]) != domain and held(domain)
        assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
        with stack_domains.stack_domain(environ=env) as child:
            assert (child.domain_id, child.shared) == (domain, False)
    assert not held(domain)
    assert "ROS_DOMAIN_ID" not in domains.self_choosing_env()


def test_the_longest_first_order_names_test_files_that_exist() -> None:
    """tests/conftest.py's LONGEST_FIRST (the order make test starts files in): a renamed file would
    silently fall back to the end of the run."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("tests_conftest", REPO_ROOT / "tests" / "conftest.py")
    conftest = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(conftest)
    longest = conftest.LONGEST_FIRST
    missing = [path for path in longest if not (REPO_ROOT / path).is_file()]
    assert not missing and len(set(longest)) == len(longest), missing
