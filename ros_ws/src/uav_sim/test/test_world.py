"""World loading: the shipped worlds, obstacle orders, and errors that name file and field."""

import itertools

import pytest
import yaml
from uav_sim.geometry import clearance
from uav_sim.world import WorldError, load_world, world_from_dict, world_to_dict

ORDERS = ["12345", "45231", "23145", "32541", "53412"]


def test_env1_matches_the_paper_text():
    w = load_world("env1")
    assert len(w.cylinders) == 21 and not w.walls
    assert all(c.radius == 0.5 for c in w.cylinders)
    assert (w.corridor.length, w.corridor.width, w.corridor.height) == (55.0, 10.0, 5.0)
    z = w.safety_zone
    assert (z.x_max - z.x_min, z.y_max - z.y_min) == (1.0, 10.0)
    by_id = {c.id: c for c in w.cylinders}
    # spacings across the corridor within each group
    groups = (((1, 2, 3, 4), 2.0), ((5, 6, 7), 2.0), ((8, 9, 10, 11), 1.5), ((12, 13, 14, 15, 16), 2.0))
    for ids, dy in groups:
        for a, b in itertools.pairwise(ids):
            assert by_id[a].y - by_id[b].y == pytest.approx(dy)
    assert by_id[5].x - by_id[1].x == 8.0
    assert by_id[8].x - by_id[5].x == 6.0 and by_id[12].x - by_id[8].x == 6.0
    assert by_id[17].x - by_id[12].x == 6.0 and by_id[21].x - by_id[17].x == 6.0


@pytest.mark.parametrize("name", ["env1", "env2", "env3"])
def test_no_trivial_straight_flight(name):
    """Straight flights along the centre line and along both side walls must hit something."""
    w = load_world(name)
    half = w.corridor.width / 2 - w.drone_radius - 0.05
    for y in (0.0, half, -half):
        pts = [[x / 10.0, y, w.start.z] for x in range(int(w.start.x * 10), int(w.safety_zone.x_min * 10))]
        assert (clearance(w, pts) < w.drone_radius).any(), (name, y)


@pytest.mark.parametrize("order", ORDERS)
def test_env2_orders_place_wall_k_at_slot_i(order):
    w = load_world("env2", order)
    assert w.obstacle_order == order
    assert [wall.id for wall in w.walls] == [int(k) for k in order]
    assert [wall.x for wall in w.walls] == [9.0, 18.0, 27.0, 36.0, 45.0]
    openings = {tuple((o.y_min, o.y_max) for o in wall.openings) for wall in w.walls}
    assert len(openings) == 5  # each wall has a distinct opening


def test_env3_differs_from_env1_and_env2():
    w1, w2, w3 = load_world("env1"), load_world("env2"), load_world("env3")
    assert w3.cylinders and w3.walls
    assert {(c.x, c.y) for c in w3.cylinders} != {(c.x, c.y) for c in w1.cylinders}
    assert [x.x for x in w3.walls] != [x.x for x in w2.walls]


def test_bad_order_names_field():
    with pytest.raises(WorldError, match=r"env2\.yaml: field 'obstacle_order'"):
        load_world("env2", "12335")


def test_unknown_name():
    with pytest.raises(WorldError, match=r"env9.*unknown world"):
        load_world("env9")
    assert issubclass(WorldError, ValueError)


def _write(tmp_path, data, name="w.yaml"):
    p = tmp_path / name
    p.write_text(yaml.safe_dump(data) if not isinstance(data, str) else data)
    return str(p)


@pytest.mark.parametrize(
    ("mutate", "field"),
    [
        (lambda d: d["cylinders"][0].update(radius="big"), "cylinders[0].radius"),
        (lambda d: d["cylinders"][1].pop("x"), "cylinders[1].x"),
        (lambda d: d["cylinders"][2].update(y=7.0), "cylinders[2].y"),
        (lambda d: d.update(colour="red"), "colour"),
        (lambda d: d["start"].update(z=9.0), "start.z"),
        (lambda d: d["corridor"].update(width=-1.0), "corridor.width"),
        (lambda d: d["altitude"].update(max=6.0), "altitude.max"),
        (
            lambda d: d.update(walls=[{"x": 5.0, "openings": [{"y_min": 1.0, "y_max": 0.0}]}]),
            "walls[0].openings[0].y_max",
        ),
        (lambda d: d["start"].update(x=12.0, y=3.0), "start"),
    ],
)
def test_malformed_file_names_file_and_field(tmp_path, mutate, field):
    d = world_to_dict(load_world("env1"))
    mutate(d)
    path = _write(tmp_path, d)
    with pytest.raises(WorldError) as exc:
        load_world(path)
    assert path in str(exc.value) and f"field '{field}'" in str(exc.value)


def test_invalid_yaml_and_missing_file(tmp_path):
    path = _write(tmp_path, "corridor: [1, 2\n")
    with pytest.raises(WorldError, match=r"w\.yaml: field '<yaml>'"):
        load_world(path)
    with pytest.raises(WorldError, match=r"w\.yaml: field '<root>'"):
        load_world(_write(tmp_path, "- 1\n- 2\n"))
    with pytest.raises(WorldError, match=r"nope\.yaml"):
        load_world(str(tmp_path / "nope.yaml"))


def test_round_trip_through_yaml(tmp_path):
    w = load_world("env3")
    w2 = load_world(_write(tmp_path, world_to_dict(w)))
    assert w2.cylinders == w.cylinders and w2.walls == w.walls and w2.start == w.start


def test_wall_boxes_cover_everything_but_the_openings():
    w = world_from_dict(
        {
            "start": {"x": 1.0},
            "walls": [{"x": 10.0, "openings": [{"y_min": -1.0, "y_max": 1.0, "z_min": 1.0, "z_max": 2.0}]}],
        }
    )
    assert len(w.boxes) == 4  # left, right, below and above the window
    area = sum((b.y_max - b.y_min) * (b.z_max - b.z_min) for b in w.boxes)
    assert area == pytest.approx(10.0 * 5.0 - 2.0 * 1.0)


def _closed_env1(wall_x: float = 30.0) -> dict:
    d = world_to_dict(load_world("env1"))
    d["walls"] = [{"id": 7, "x": wall_x, "openings": [{"y_min": -5.0, "y_max": -4.8}]}]  # 0.2 m: too narrow
    return d


def test_a_world_without_a_free_path_is_rejected_naming_the_wall(tmp_path):
    path = _write(tmp_path, _closed_env1())
    with pytest.raises(WorldError) as exc:
        load_world(path)
    text = str(exc.value)
    assert path in text and "no free path" in text, text
    assert text.split("closed by ")[1].split(";")[0] == "wall 7 (x = 30.00 m)", text  # not the cylinders


def test_cylinders_that_close_a_gap_are_named(tmp_path):
    d = world_to_dict(load_world("env1"))
    d["cylinders"] = [{"id": 40 + i, "x": 30.0, "y": -4.5 + i, "radius": 0.5} for i in range(10)]  # a fence
    with pytest.raises(WorldError) as exc:
        load_world(_write(tmp_path, d))
    named = str(exc.value).split("closed by ")[1].split(";")[0]
    assert named.startswith("cylinder 4") and "wall" not in named, named


def test_closed_worlds_load_with_the_flag_or_the_yaml_field(tmp_path):
    path = _write(tmp_path, _closed_env1())
    assert len(load_world(path, check_path=False).walls) == 1
    d = _closed_env1()
    d["check_path"] = False
    assert len(load_world(_write(tmp_path, d)).walls) == 1
    d["check_path"] = "no"
    with pytest.raises(WorldError, match="field 'check_path'"):
        load_world(_write(tmp_path, d))


def test_oversized_binary_and_non_regular_world_files_are_refused_unparsed(tmp_path):
    big = tmp_path / "big.yaml"
    big.write_text("# " + "x" * 100 + "\n" + yaml.safe_dump(world_to_dict(load_world("env1"))))
    with pytest.raises(WorldError, match="bytes, more than the 64"):
        load_world(str(big), max_bytes=64)
    binary = tmp_path / "b.yaml"
    binary.write_bytes(b"\x7fELF\x00\x01\x02" * 10)
    with pytest.raises(WorldError, match="binary data"):
        load_world(str(binary))
    latin = tmp_path / "l.yaml"
    latin.write_bytes(b"name: caf\xe9\n")
    with pytest.raises(WorldError, match="not UTF-8"):
        load_world(str(latin))
    (tmp_path / "dir.yaml").mkdir()
    with pytest.raises(WorldError, match="no such world file"):
        load_world(str(tmp_path / "dir.yaml"))
