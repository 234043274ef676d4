"""Bag episodes -> a local Minari dataset (``dacsac bag export --format minari``).

Every episode :class:`~dacsac_trainer.bags.reader.EpisodeReader` rebuilds becomes one Minari episode
(``minari.create_dataset_from_buffers``, HDF5 storage, no JPEG: depth is stored losslessly):

- ``observations``: a dict of ``T + 1`` entries, the observations of the episode's ``T`` transitions
  and the last one's next observation: ``depth`` float32 metres, shape ``(1, H, W)``, at the bag's
  resolution, clipped to ``max_range_m`` as the reader clips it (REP 118 invalid-pixel markers, NaN,
  0, +-Inf, are kept as they came, as in the reader's episodes; the result counts them); ``state``
  float32 ``(cos, sin)`` of the heading error to the goal;
- ``actions``: ``T`` commands, float32 ``(v m/s, yaw rate rad/s)`` within the action bounds the reader
  clipped them to (or Discrete(3) indices if an episode holds those);
- ``rewards`` (float64, the reader's values exactly), ``terminations``, ``truncations``;
- ``infos`` (``T + 1`` entries each): ``success`` (the episode arrived: the dual-pool label),
  ``episode`` (the source episode's index in export order) and ``step`` (step id of each observation,
  -1 where unknown).

An episode flushed with missing transitions (:attr:`FinishedEpisode.missing`) has gaps; a Minari
episode is one unbroken chain of observations, so such an episode is written as one Minari episode per
unbroken run (its flags kept as the reader made them; ``infos["episode"]`` names the source).

The dataset's metadata carries a ``dacsac`` entry: the bags, units, ``max_range_m``, the action bounds,
per source episode its namespace, bag episode id, outcome, success, completeness and Minari episode ids,
and the Minari ids of the success and failure episodes, so the dual-buffer split survives::

    ds = minari.load_dataset("dacsac/corridor-v0")        # MINARI_DATASETS_PATH=<root>
    good = ds.filter_episodes(lambda ep: bool(ep.infos["success"][0]))

Datasets go under ``root`` (``--minari-root``), else ``$MINARI_DATASETS_PATH``, else Minari's default
``~/.minari/datasets``; the id is ``dacsac/<name>-v0`` unless ``name`` is a whole id already.
"""

from __future__ import annotations

import os
import re
import shutil
import warnings
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from dacsac_trainer.assembler import FinishedEpisode
from dacsac_trainer.bags.drone import DroneRules
from dacsac_trainer.bags.raw import BagError
from dacsac_trainer.bags.reader import EpisodeReader
from dacsac_trainer.transition import Transition

NAMESPACE = "dacsac"
ROOT_ENV = "MINARI_DATASETS_PATH"
_ID_RE = re.compile(r"^(?:[-_\w][-_\w/]*[-_\w]+/)?[-_\w]+?-v\d+$")
_NAME_BAD = re.compile(r"[^-_\w]+")


def dataset_id_for(name: str, namespace: str = NAMESPACE, version: int = 0) -> str:
    """``namespace/<name>-v<version>``; a ``name`` that is a whole Minari id already is kept as it is.

    Characters a Minari id cannot hold (anything but letters, digits, ``-`` and ``_``) become ``_``.
    """
    if _ID_RE.match(name):
        return name
    clean = _NAME_BAD.sub("_", name).strip("_") or "bags"
    return f"{namespace}/{clean}-v{int(version)}"


def default_root() -> Path:
    """Where Minari keeps local datasets now: ``$MINARI_DATASETS_PATH``, else ``~/.minari/datasets``."""
    env = os.environ.get(ROOT_ENV)
    return Path(env) if env else Path.home() / ".minari" / "datasets"


@contextmanager
def minari_root(root: str | Path | None) -> Iterator[Path]:
    """Point Minari (which reads ``MINARI_DATASETS_PATH`` on every call) at ``root`` for the block."""
    if root is None:
        yield default_root()
        return
    old = os.environ.get(ROOT_ENV)
    os.environ[ROOT_ENV] = str(Path(root).resolve())
    try:
        yield Path(os.environ[ROOT_ENV])
    finally:
        if old is None:
            os.environ.pop(ROOT_ENV, None)
        else:
            os.environ[ROOT_ENV] = old


# ------------------------------------------------------------------------------------------- spaces
def observation_space(obs: dict[str, np.ndarray], max_range_m: float) -> Any:
    """gymnasium Dict of one observation: ``depth`` Box [0, max_range_m] m float32 (1, H, W), ``state``
    Box [-1, 1] (cos, sin) float32 (2,); any other key an unbounded Box of its shape and dtype."""
    from gymnasium import spaces

    if not isinstance(obs, dict):
        raise ValueError(f"observations are {type(obs).__name__}, expected a dict (depth, state)")
    subs: dict[str, Any] = {}
    for key, value in obs.items():
        a = np.asarray(value)
        if key == "depth":
            subs[key] = spaces.Box(0.0, float(max_range_m), shape=a.shape, dtype=np.float32)
        elif key == "state":
            subs[key] = spaces.Box(-1.0, 1.0, shape=a.shape, dtype=np.float32)
        else:
            subs[key] = spaces.Box(-np.inf, np.inf, shape=a.shape, dtype=a.dtype)
    return spaces.Dict(subs)


def action_space(action: Any, low: np.ndarray, high: np.ndarray) -> Any:
    """Box(low, high) float32 of the physical command (v m/s, yaw rate rad/s), or Discrete(3)
    (forward, left, right) when the episodes hold integer indices."""
    from gymnasium import spaces

    a = np.asarray(action)
    if a.ndim == 0 and np.issubdtype(a.dtype, np.integer):
        return spaces.Discrete(3)
    return spaces.Box(np.asarray(low, np.float32), np.asarray(high, np.float32), dtype=np.float32)


# ----------------------------------------------------------------------------------------- episodes
def _same_obs(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> bool:
    return a.keys() == b.keys() and all(
        np.array_equal(np.asarray(a[k]), np.asarray(b[k]), equal_nan=True) for k in a
    )


def unbroken_runs(transitions: Sequence[Transition]) -> list[list[Transition]]:
    """Split an episode where a transition's next observation is not the following one's observation
    (step ids not consecutive, or the observations differ): the gaps a flushed episode has."""
    runs: list[list[Transition]] = []
    for t in transitions:
        if runs:
            prev = runs[-1][-1]
            steps_known = prev.step >= 0 and t.step >= 0
            if (not steps_known or t.step == prev.step + 1) and _same_obs(prev.next_obs, t.obs):
                runs[-1].append(t)
                continue
        runs.append([t])
    return runs


def episode_buffer(run: Sequence[Transition], minari_id: int, success: bool, source: int) -> Any:
    """One ``minari.data_collector.EpisodeBuffer`` of an unbroken run of transitions (see the module
    docstring for the arrays and their units)."""
    from minari.data_collector import EpisodeBuffer

    obs = [t.obs for t in run] + [run[-1].next_obs]
    observations = {k: np.stack([np.asarray(o[k]) for o in obs]) for k in obs[0]}
    first = np.asarray(run[0].action)
    discrete = first.ndim == 0 and np.issubdtype(first.dtype, np.integer)
    actions = np.asarray([t.action for t in run], dtype=np.int64 if discrete else np.float32)
    steps = [t.step for t in run]
    steps.append(run[-1].step + 1 if run[-1].step >= 0 else -1)
    n = len(run) + 1
    return EpisodeBuffer(
        id=minari_id,
        observations=observations,
        actions=actions,
        rewards=np.asarray([t.reward for t in run], dtype=np.float64),
        terminations=np.asarray([t.terminated for t in run], dtype=bool),
        truncations=np.asarray([t.truncated for t in run], dtype=bool),
        infos={
            "success": np.full(n, bool(success)),
            "episode": np.full(n, int(source), dtype=np.int64),
            "step": np.asarray(steps, dtype=np.int64),
        },
    )


def _invalid_pixels(depth: np.ndarray, max_range_m: float) -> int:
    d = np.asarray(depth)
    return int(np.count_nonzero(~(np.isfinite(d) & (d >= 0) & (d <= max_range_m))))


# ------------------------------------------------------------------------------------------- export
def export_minari(
    bags: Sequence[str | Path],
    name: str,
    rules: DroneRules | None = None,
    root: str | Path | None = None,
    max_range_m: float = 20.0,
    force_drone: bool = False,
    author: str | None = None,
    author_email: str | None = None,
    code_permalink: str | None = None,
    description: str | None = None,
) -> dict[str, Any]:
    """Write the episodes rebuilt from ``bags`` as the local Minari dataset ``dataset_id_for(name)``
    under ``root`` (default: :func:`default_root`), one episode at a time (a large bag never has to fit
    in memory). ``max_range_m`` (m) is the depth clip and the depth space's upper bound.

    Returns the id, the dataset folder, counts (source episodes, Minari episodes, transitions,
    successes, invalid depth pixels) and the reader's problems. Raises :class:`BagError` when the bags
    hold no transition and ``ValueError`` when the dataset exists already or the episodes' shapes
    differ; nothing is left behind in either case.
    """
    import minari

    dataset_id = dataset_id_for(name)
    reader = EpisodeReader(bags, drone=rules, force_drone=force_drone, max_range_m=max_range_m)
    with minari_root(root) as where:
        folder = where / dataset_id
        if folder.exists():
            raise ValueError(
                f"Minari dataset {dataset_id} exists already at {folder}; remove it or pick --name"
            )
        dataset = None
        sources: list[dict[str, Any]] = []
        n_minari = transitions = invalid = 0
        spaces: tuple[Any, Any] | None = None
        try:
            for source, (ns, ep) in enumerate(reader.episodes()):
                if spaces is None:
                    spaces = (
                        observation_space(ep.transitions[0].obs, max_range_m),
                        action_space(ep.transitions[0].action, reader.low, reader.high),
                    )
                ids = []
                buffers = []
                for run in unbroken_runs(ep.transitions):
                    buf = episode_buffer(run, n_minari, ep.success, source)
                    _check_shapes(buf, spaces, source)
                    invalid += _invalid_pixels(buf.observations.get("depth", np.zeros(0)), max_range_m)
                    buffers.append(buf)
                    ids.append(n_minari)
                    n_minari += 1
                    transitions += len(run)
                if dataset is None:
                    dataset = _create(
                        dataset_id, buffers, spaces, author, author_email, code_permalink, description, reader
                    )
                else:
                    dataset.update_dataset_from_buffer(buffers)
                sources.append(_source_entry(ns, ep, ids))
            if dataset is None:
                raise BagError(
                    f"no transitions in {', '.join(map(str, bags))}: {reader.report.problem_lines()}"
                )
            dataset.storage.update_metadata({"dacsac": _metadata(bags, reader, max_range_m, sources)})
        except BaseException:
            if dataset is not None or folder.exists():
                shutil.rmtree(folder, ignore_errors=True)
            raise
        del dataset
        check = minari.load_dataset(dataset_id)
        total = int(check.total_episodes)
    return {
        "out": str(folder),
        "dataset_id": dataset_id,
        "root": str(where),
        "episodes": reader.stats.episodes,
        "minari_episodes": total,
        "transitions": transitions,
        "successes": reader.stats.successes,
        "invalid_depth_pixels": invalid,
        "problems": reader.report.problem_lines(),
    }


def _create(
    dataset_id: str,
    buffers: list[Any],
    spaces: tuple[Any, Any],
    author: str | None,
    author_email: str | None,
    code_permalink: str | None,
    description: str | None,
    reader: EpisodeReader,
) -> Any:
    import minari

    text = description or (
        "DAC-SAC UAV corridor flight rebuilt from rosbag2 (MCAP) bags by dacsac bag export: depth (m) and "
        "heading state (cos, sin) observations, (v m/s, yaw rate rad/s) actions; infos['success'] and "
        "metadata['dacsac'] give the success / failure split of the dual buffers."
    )
    with warnings.catch_warnings():
        # Minari warns for every optional field left out (author, e-mail, permalink, eval env) and for the
        # missing env spec: bags come from a simulator or a real drone, not from a registered gymnasium env
        warnings.filterwarnings("ignore", message=r"`\w+` is set to None", category=UserWarning)
        warnings.filterwarnings("ignore", message=r"env_spec is None", category=UserWarning)
        return minari.create_dataset_from_buffers(
            dataset_id,
            buffers,
            observation_space=spaces[0],
            action_space=spaces[1],
            algorithm_name="recorded policy (dacsac bag export; mode: "
            + ",".join(sorted(set(reader.stats.mode.values())) or ["?"])
            + ")",
            author=author,
            author_email=author_email,
            code_permalink=code_permalink,
            description=text,
            data_format="hdf5",
            jpeg_encoding=False,
        )


def _check_shapes(buf: Any, spaces: tuple[Any, Any], source: int) -> None:
    obs_space, act_space = spaces
    for key, sub in obs_space.spaces.items():
        got = buf.observations.get(key)
        if got is None or got.shape[1:] != sub.shape:
            shape = None if got is None else got.shape[1:]
            raise ValueError(
                f"episode {source}: observation {key!r} has shape {shape}, the dataset's is {sub.shape} "
                "(bags of different image sizes need separate datasets)"
            )
    if buf.actions.shape[1:] != (act_space.shape or ()):
        raise ValueError(
            f"episode {source}: actions of shape {buf.actions.shape[1:]}, expected {act_space.shape}"
        )


def _source_entry(ns: str, ep: FinishedEpisode, ids: list[int]) -> dict[str, Any]:
    return {
        "namespace": ns,
        "episode_id": int(ep.episode_id),
        "outcome": ep.outcome,
        "success": bool(ep.success),
        "length": int(ep.length),
        "complete": bool(ep.complete),
        "missing": int(ep.missing),
        "total_reward": float(ep.total_reward),
        "minari_episodes": ids,
    }


def _metadata(
    bags: Sequence[str | Path], reader: EpisodeReader, max_range_m: float, sources: list[dict[str, Any]]
) -> dict[str, Any]:
    success = [i for s in sources if s["success"] for i in s["minari_episodes"]]
    failure = [i for s in sources if not s["success"] for i in s["minari_episodes"]]
    return {
        "bags": [str(b) for b in bags],
        "units": {
            "depth": "m",
            "state": "(cos, sin) of the heading error",
            "action": "v m/s, yaw rate rad/s",
        },
        "max_range_m": float(max_range_m),
        "action_low": [float(v) for v in reader.low],
        "action_high": [float(v) for v in reader.high],
        "mode": dict(reader.stats.mode),
        "episodes": sources,
        "success_episodes": success,
        "failure_episodes": failure,
    }
