"""``dacsac bag export --format minari``: a small drone bag written as a Minari dataset and read back with
Minari's own loader, episode by episode against EpisodeReader; gaps of a flushed episode; the CLI hook."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import minari  # a required dependency (requirements/base.txt): no skip when it is missing
import numpy as np
import pytest
from dacsac_trainer.bags.drone import DroneRules
from dacsac_trainer.bags.minari_export import dataset_id_for, export_minari, unbroken_runs
from dacsac_trainer.bags.reader import EpisodeReader
from dacsac_trainer.bags.tools import add_export_arguments, export_main
from dacsac_trainer.transition import Transition
from test_bag_files import drone_bag

GOAL = (20.0, 0.0, 1.5)


def _rules() -> DroneRules:
    return DroneRules(goal=GOAL, collision="depth:0.35", arrival_radius_m=1.0, gap_s=1.0, lag_s=0.5)


@pytest.fixture
def bag(tmp_path: Path) -> Path:
    path = tmp_path / "flights"
    ok = [(2.0 * k, 0.0, 5.0 + 0.1 * k) for k in range(11)]  # arrives at x = 20
    crash = [(0.5 * k, 0.2 * k, 5.0 if k < 4 else 0.2) for k in range(8)]  # collision at step 4
    drone_bag(path, [ok, crash])
    return path


def test_minari_dataset_matches_the_reader(bag: Path, tmp_path: Path, monkeypatch) -> None:
    monkeypatch.delenv("MINARI_DATASETS_PATH", raising=False)
    root = tmp_path / "minari"
    res = export_minari([bag], "corridor", _rules(), root=root, max_range_m=20.0)
    assert res["dataset_id"] == "dacsac/corridor-v0"
    assert "MINARI_DATASETS_PATH" not in os.environ  # --minari-root does not leak
    expected = [ep for _ns, ep in EpisodeReader([bag], drone=_rules(), max_range_m=20.0).episodes()]
    assert [(ep.outcome, ep.length) for ep in expected] == [("arrived", 10), ("collision", 4)]

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(root))
    ds = minari.load_dataset("dacsac/corridor-v0")
    assert ds.total_episodes == 2 and ds.total_steps == 14
    assert res["minari_episodes"] == 2 and res["transitions"] == 14 and res["successes"] == 1
    assert ds.observation_space["depth"].shape == (1, 8, 8)
    assert ds.observation_space["depth"].high.max() == pytest.approx(20.0)
    assert ds.action_space.shape == (2,)
    np.testing.assert_array_equal(ds.action_space.low, EpisodeReader([bag]).low)
    for got, ep in zip(ds.iterate_episodes(), expected, strict=True):
        tr = ep.transitions
        assert len(got) == ep.length
        np.testing.assert_array_equal(got.rewards, [t.reward for t in tr])
        np.testing.assert_array_equal(got.actions, np.asarray([t.action for t in tr], np.float32))
        np.testing.assert_array_equal(got.terminations, [t.terminated for t in tr])
        np.testing.assert_array_equal(got.truncations, [t.truncated for t in tr])
        for key in ("depth", "state"):
            want = np.stack([t.obs[key] for t in tr] + [tr[-1].next_obs[key]])
            assert got.observations[key].dtype == np.float32
            np.testing.assert_array_equal(got.observations[key], want)
        assert got.infos["success"].tolist() == [ep.success] * (ep.length + 1)
    # the dual-pool split survives: infos and metadata
    good = ds.filter_episodes(lambda e: bool(e.infos["success"][0]))
    assert good.total_episodes == 1
    meta = ds.storage.metadata["dacsac"]
    assert meta["success_episodes"] == [0] and meta["failure_episodes"] == [1]
    assert [e["outcome"] for e in meta["episodes"]] == ["arrived", "collision"]
    with pytest.raises(ValueError, match="exists already"):
        export_minari([bag], "corridor", _rules(), root=root)


def test_cli_format_minari(bag: Path, tmp_path: Path, monkeypatch, capsys) -> None:
    parser = argparse.ArgumentParser()
    add_export_arguments(parser)
    root = tmp_path / "cli"
    args = parser.parse_args(
        [str(bag), "--format", "minari", "--minari-root", str(root), "--goal", "20,0,1.5", "--gap-s", "1"]
    )
    assert export_main(args) == 0
    assert '"dataset_id": "dacsac/flights-v0"' in capsys.readouterr().out
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(root))
    assert minari.load_dataset("dacsac/flights-v0").total_episodes == 2
    assert export_main(parser.parse_args([str(bag)])) == 2  # npz still needs --out
    assert dataset_id_for("my bag.v2") == "dacsac/my_bag_v2-v0"
    assert dataset_id_for("other/name-v3") == "other/name-v3"


def test_a_flushed_episode_with_a_gap_is_split_into_unbroken_runs() -> None:
    def obs(k: int) -> dict[str, np.ndarray]:
        return {"depth": np.full((1, 2, 2), float(k), np.float32), "state": np.zeros(2, np.float32)}

    steps = [0, 1, 3, 4]  # step 2 -> 3 missing
    tr = [Transition(obs(k), np.zeros(2, np.float32), 1.0, obs(k + 1), False, step=k) for k in steps]
    runs = unbroken_runs(tr)
    assert [[t.step for t in r] for r in runs] == [[0, 1], [3, 4]]
