"""What a reset request may load (uav_sim.access): shipped names, random, the node's own world file and
.yaml files inside world_dirs; every other request is refused with a reason that quotes no file."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
import yaml
from uav_sim.access import MAX_REASON_CHARS, reply_reason, resolve_reset_world
from uav_sim.world import WorldError, load_world, world_to_dict

SECRET = "SECRET_TOKEN_7f3a"


@pytest.fixture
def tree(tmp_path: Path) -> dict[str, Path]:
    worlds = tmp_path / "worlds"
    worlds.mkdir()
    (worlds / "sub").mkdir()
    good = worlds / "good.yaml"
    good.write_text(yaml.safe_dump(world_to_dict(load_world("env1"))))
    (worlds / "sub" / "nested.yaml").write_text(good.read_text())
    outside = tmp_path / "outside.yaml"
    outside.write_text(f"{SECRET}: 1\n")
    (worlds / "escape.yaml").symlink_to(outside)
    (worlds / "inner_link.yaml").symlink_to(good)
    (worlds / "dir.yaml").mkdir()
    (worlds / "binary.yaml").write_bytes(b"\x7fELF\x02\x01\x01\x00" + SECRET.encode() + b"\x00" * 64)
    (worlds / "other.yaml").write_text(f"{SECRET}: hello\nlist: [1, 2]\n")
    (worlds / "value.yaml").write_text(f"start: {{x: 2.0}}\ncorridor: {{length: {SECRET}}}\n")
    (worlds / "huge.yaml").write_text("# " + "x" * (2 << 20) + "\n")
    (worlds / "notes.txt").write_text(f"{SECRET}\n")
    return {"worlds": worlds, "good": good, "outside": outside}


def _refused(name: str, tree: dict[str, Path], own: str = "env1") -> str:
    with pytest.raises(WorldError) as exc:
        path = resolve_reset_world(name, [str(tree["worlds"])], own)
        load_world(path)
    reason = reply_reason(exc.value)
    assert SECRET not in reason and len(reason) <= MAX_REASON_CHARS, reason
    return reason


def test_shipped_random_and_files_inside_world_dirs_are_allowed(tree) -> None:
    dirs = [str(tree["worlds"])]
    for name in ("env1", "env2", "env3", "random", "random:42", "random:-3"):
        assert resolve_reset_world(name, dirs) == name
    assert resolve_reset_world("good.yaml", dirs) == str(tree["good"].resolve())
    assert resolve_reset_world(str(tree["good"]), dirs) == str(tree["good"].resolve())
    assert resolve_reset_world("sub/nested.yaml", dirs).endswith("nested.yaml")
    assert resolve_reset_world("inner_link.yaml", dirs) == str(tree["good"].resolve())  # a link that stays in
    assert resolve_reset_world("sub/../good.yaml", dirs) == str(tree["good"].resolve())
    assert load_world(resolve_reset_world("good.yaml", dirs)).name


def test_the_nodes_own_world_file_is_allowed_without_world_dirs(tree) -> None:
    own = str(tree["outside"])
    assert resolve_reset_world(own, [], own) == str(tree["outside"].resolve())
    with pytest.raises(WorldError, match="world_dirs, which is empty"):
        resolve_reset_world(str(tree["good"]), [], own)


@pytest.mark.parametrize(("name", "needle"), [
    ("../outside.yaml", "outside the world_dirs"),
    ("sub/../../outside.yaml", "outside the world_dirs"),
    ("escape.yaml", "outside the world_dirs"),  # a symlink out of the directory
    ("/etc/passwd", "unknown world"),
    ("/etc/hostname.yaml", "no such world file"),
    ("missing.yaml", "no such world file"),
    ("notes.txt", "unknown world"),
    ("dir.yaml", "not a regular file"),
    ("binary.yaml", "binary data"),
    ("huge.yaml", "more than the"),
    ("other.yaml", "field '<root>': has an unknown key"),
    ("value.yaml", "field 'corridor.length': expected a finite number"),
    ("random:1e9", "unknown world"),
    ("x" * 5000 + ".yaml", "longer than"),
    ("good.yaml\0", "not text"),
])
def test_hostile_names_are_refused_with_a_short_reason(tree, name: str, needle: str) -> None:
    if name.startswith("/"):
        name = str(Path(name))
    reason = _refused(name, tree)
    assert needle in reason, reason


def test_absolute_paths_outside_world_dirs_are_refused(tree) -> None:
    assert "outside the world_dirs" in _refused(str(tree["outside"]), tree)


def test_a_closed_world_is_refused_naming_the_wall(tree) -> None:
    d = world_to_dict(load_world("env1"))
    d["walls"] = [{"id": 4, "x": 25.0, "openings": []}]
    (tree["worlds"] / "closed.yaml").write_text(yaml.safe_dump(d))
    reason = _refused("closed.yaml", tree)
    assert "no free path" in reason and "wall 4" in reason, reason


def test_reason_drops_values_and_unknown_keys() -> None:
    exc = WorldError(f"/w/x.yaml: field 'walls[0].{SECRET}': unknown key (allowed: ['id', 'x'])")
    assert reply_reason(exc) == "field 'walls[0]': has an unknown key"
    exc = WorldError(f"/w/x.yaml: field 'corridor.width': expected a finite number, got '{SECRET}'")
    assert reply_reason(exc) == "field 'corridor.width': expected a finite number"
    exc = WorldError(f"/w/x.yaml: field 'obstacle_order': '{SECRET}' is not a permutation of 12345")
    assert SECRET not in reply_reason(exc)
    assert len(reply_reason(WorldError("y" * 10_000))) == MAX_REASON_CHARS


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs here")
def test_a_fifo_is_refused_without_blocking(tree) -> None:
    os.mkfifo(tree["worlds"] / "pipe.yaml")
    assert "not a regular file" in _refused("pipe.yaml", tree)
