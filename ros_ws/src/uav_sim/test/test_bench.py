"""The benchmark runs through its CLI-style entry point and writes every figure as JSON."""

import argparse
import json

from uav_sim import bench


def test_bench_writes_json(tmp_path, capsys):
    parser = argparse.ArgumentParser()
    bench.add_arguments(parser)
    out = tmp_path / "b.json"
    args = parser.parse_args(
        [
            "--seconds",
            "0.02",
            "--repeats",
            "1",
            "--batch",
            "8",
            "--num-envs",
            "4",
            "--width",
            "16",
            "--height",
            "16",
            "--json",
            str(out),
        ]
    )
    assert bench.main(args) == 0
    res = json.loads(out.read_text())
    for key in (
        "analytic_fps_single",
        "analytic_fps_batched",
        "pybullet_fps_single",
        "pybullet_fps_batched",
        "env_steps_per_s_single",
        "env_steps_per_s_vector",
    ):
        assert res[key] > 0
    assert res["resolution"] == [16, 16]
    assert "frames/s" in capsys.readouterr().out
