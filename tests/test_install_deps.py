"""scripts/install_deps.py: the pinned install of `make setup` (uv with pip's sources, pip as fallback)."""

from __future__ import annotations

import importlib.util
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
SCRIPT = REPO_ROOT / "scripts" / "install_deps.py"
REQUIREMENTS = ["-r", str(REPO_ROOT / "requirements" / "base.txt"),
                "-r", str(REPO_ROOT / "requirements" / "ros-build.txt"),
                "-c", str(REPO_ROOT / "requirements" / "constraints.txt")]


def _load():
    spec = importlib.util.spec_from_file_location("install_deps", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    assert spec.loader is not None
    spec.loader.exec_module(module)
    return module


def _pip_conf(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, text: str) -> None:
    conf = tmp_path / "pip.conf"
    conf.write_text(text)
    monkeypatch.setenv("PIP_CONFIG_FILE", str(conf))
    for var in ("PIP_FIND_LINKS", "PIP_CONSTRAINT"):
        monkeypatch.delenv(var, raising=False)


def test_pip_find_links_and_constraints_reach_uv(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """What pip is configured with (find-links, a global constraints file) is passed on to uv, which
    does not read pip.conf; a local location that does not exist is dropped (uv would stop on it)."""
    wheels, cap = tmp_path / "wheels", tmp_path / "cap.txt"
    wheels.mkdir()
    cap.write_text("torch<=99\n")
    _pip_conf(tmp_path, monkeypatch, f"[global]\nfind-links = {wheels} {tmp_path / 'missing'}\n"
                                     f"    https://example.invalid/wheels\nconstraint = {cap}\n")
    monkeypatch.setenv("PIP_FIND_LINKS", f"file://{wheels}")
    mod = _load()
    cmd = mod.uv_command("/venv/bin/uv", ["req.txt"], ["pins.txt"], ["--dry-run"])
    # bytecode at install time, as pip does: with PYTHONDONTWRITEBYTECODE nothing would cache it later
    assert cmd[:5] == ["/venv/bin/uv", "pip", "install", "--compile-bytecode", "--python"]
    links = [cmd[i + 1] for i, arg in enumerate(cmd) if arg == "--find-links"]
    assert sorted(links) == sorted([str(wheels), "https://example.invalid/wheels", f"file://{wheels}"])
    constraints = [cmd[i + 1] for i, arg in enumerate(cmd) if arg == "-c"]
    # pip >= 24 also lists the machine's own global file beside PIP_CONFIG_FILE's; passing both is harmless
    assert constraints[0] == "pins.txt" and str(cap) in constraints
    assert cmd[-3:] == ["-r", "req.txt", "--dry-run"]


def test_a_missing_requirements_file_is_a_clear_error(tmp_path: Path) -> None:
    result = subprocess.run([sys.executable, str(SCRIPT), "-r", str(tmp_path / "nope.txt")],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert "no such file" in result.stderr and "nope.txt" in result.stderr


def test_the_setup_venv_already_holds_the_pinned_set() -> None:
    """The install `make setup` ran, dry-run again with uv: the pinned set (torch's CPU build among
    it) is what this environment holds, so nothing would change."""
    assert shutil.which("uv", path=str(Path(sys.executable).parent)), \
        "uv is not in the venv: make setup installs it (requirements/constraints.txt pins it)"
    result = subprocess.run([sys.executable, str(SCRIPT), *REQUIREMENTS, "--dry-run"],
                            capture_output=True, text=True, timeout=120)
    output = result.stdout + result.stderr
    assert result.returncode == 0, output[-3000:]
    assert "install_deps:" not in output, output[-3000:]  # uv ran; no fallback to pip
    assert "Would make no changes" in output, output[-3000:]


@pytest.mark.parametrize("uv_rc", [None, 1])
def test_without_a_working_uv_the_same_install_runs_with_pip(uv_rc: int | None, monkeypatch, capsys) -> None:
    """No uv beside the interpreter, or uv failing: the same requirements go to pip, with a note why."""
    mod = _load()
    calls: list[list[str]] = []
    fake_uv = None if uv_rc is None else "/venv/bin/uv"
    monkeypatch.setattr(mod.shutil, "which", lambda name, path=None: fake_uv)

    def call(cmd: list[str]) -> int:
        calls.append(cmd)
        return uv_rc if cmd[0] == "/venv/bin/uv" else 0

    monkeypatch.setattr(mod.subprocess, "call", call)
    base = str(REPO_ROOT / "requirements" / "base.txt")
    assert mod.main(["--quiet", "-r", base, "--dry-run"]) == 0
    assert calls[-1] == [sys.executable, "-m", "pip", "install", "-r", base, "--quiet", "--dry-run"]
    assert len(calls) == (1 if uv_rc is None else 2)
    note = capsys.readouterr().err
    assert ("uv is not in this environment" if uv_rc is None else "uv exited with 1") in note


def test_dacsac_installer_pip_skips_uv(monkeypatch) -> None:
    """DACSAC_INSTALLER=pip: pip from the start, uv never called even where it is installed."""
    mod = _load()
    calls: list[list[str]] = []
    monkeypatch.setattr(mod.shutil, "which", lambda name, path=None: "/venv/bin/uv")
    monkeypatch.setattr(mod.subprocess, "call", lambda cmd: calls.append(cmd) or 0)
    monkeypatch.setenv("DACSAC_INSTALLER", "pip")
    base = str(REPO_ROOT / "requirements" / "base.txt")
    assert mod.main(["-r", base]) == 0
    assert calls == [[sys.executable, "-m", "pip", "install", "-r", base]]


def test_cmake_path_fix_leaves_other_hard_links_alone(tmp_path: Path) -> None:
    """scripts/fix_ros_cmake_paths.py rewrites a venv's CMake file without touching the installer's
    cache: uv hard-links installed files to it, so the cached copy must keep the wheel's own paths."""
    spec = importlib.util.spec_from_file_location("fix_ros_cmake_paths",
                                                  REPO_ROOT / "scripts" / "fix_ros_cmake_paths.py")
    fix = importlib.util.module_from_spec(spec)
    assert spec.loader is not None
    spec.loader.exec_module(fix)
    original = f'set(_include "{fix.BUILD_NUMPY_INCLUDE};{fix.BUILD_PYTHON_INCLUDE}")\n'
    cached = tmp_path / "cache" / "std_msgsExport.cmake"
    cached.parent.mkdir()
    cached.write_text(original)
    installed = tmp_path / "venv" / "share" / "std_msgs" / "cmake" / "std_msgsExport.cmake"
    installed.parent.mkdir(parents=True)
    installed.hardlink_to(cached)
    assert fix.rewrite(tmp_path / "venv") == 1
    assert cached.read_text() == original
    rewritten = installed.read_text()
    assert fix.BUILD_NUMPY_INCLUDE not in rewritten and fix.BUILD_PYTHON_INCLUDE not in rewritten
    assert installed.stat().st_mode == cached.stat().st_mode and installed.stat().st_nlink == 1
    assert fix.rewrite(tmp_path / "venv") == 0  # idempotent
    assert sorted(p.name for p in installed.parent.iterdir()) == [installed.name]
