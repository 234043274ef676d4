"""Generated worlds are solvable, non-trivial and deterministic per seed; the shipped worlds are solvable."""

import numpy as np
import pytest
from uav_sim.generator import GeneratorConfig, free_path, generate_world, straight_line_free
from uav_sim.geometry import clearance
from uav_sim.world import load_world


@pytest.mark.parametrize(
    ("name", "order"),
    [
        ("env1", None),
        ("env2", "12345"),
        ("env2", "45231"),
        ("env2", "23145"),
        ("env2", "32541"),
        ("env2", "53412"),
        ("env3", None),
    ],
)
def test_shipped_worlds_are_solvable(name, order):
    world = load_world(name, order)
    path = free_path(world)
    assert path is not None
    # the grid path keeps the drone clear of everything
    pts = np.column_stack([path, np.full(len(path), world.start.z)])
    assert (clearance(world, pts) >= world.drone_radius).all()
    assert world.safety_zone.contains(*path[-1])


def test_generator_is_deterministic_and_solvable():
    a, b, c = generate_world(7), generate_world(7), generate_world(8)
    assert a == b and a != c
    for w in (a, c):
        assert free_path(w) is not None
        edge = w.corridor.width / 2 - w.drone_radius - 0.05
        assert not any(straight_line_free(w, y) for y in (0.0, edge, -edge))


def test_random_names_load():
    assert load_world("random:7") == generate_world(7)
    assert load_world("random").name == "random:0"


def test_generator_only_returns_solvable_worlds():
    # a dense config: many draws are unsolvable, every returned world still has a path
    cfg = GeneratorConfig(n_cylinders=(30, 40), n_walls=(3, 5), opening_width=(0.8, 1.5), max_openings=1)
    for seed in range(3):
        assert free_path(generate_world(seed, cfg)) is not None


def test_blocked_world_has_no_path():
    from uav_sim.world import world_from_dict

    w = world_from_dict(
        {"start": {"x": 2.0}, "walls": [{"x": 20.0, "openings": [{"y_min": 0.0, "y_max": 0.4}]}]}
    )
    assert free_path(w) is None
