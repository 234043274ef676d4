"""Replay pools: a compact frame ring (``ReplayPool``) and the dual success/failure pool (``DualPool``).

Depth is stored at network resolution, already normalized to [0, 1], as uint8 (x 255, about 0.4 %
of max range per step) or float16. Consecutive transitions of an episode share frames: slot j holds
frame j and, when ``valid[j]``, the transition frame j -> frame j+1 (mod capacity). So one
32x32 uint8 transition costs ~1 KiB and 1e6 of them ~1 GiB.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch


@dataclass
class EpisodeArrays:
    """One episode in pool form: F frames, T <= F - 1 transitions.

    depth: (F, 1, S, S) float32 in [0, 1]; state: (F, state_dim); valid: (F,) bool, True where frame
    j starts a transition to frame j + 1; action (F, action_dim), reward (F,), terminated (F,) are
    read only where valid.
    """

    depth: np.ndarray
    state: np.ndarray
    action: np.ndarray
    reward: np.ndarray
    terminated: np.ndarray
    valid: np.ndarray


class ReplayPool:
    """Ring buffer of frames with transitions between consecutive frames."""

    def __init__(
        self,
        capacity: int,
        obs_shape: tuple[int, ...],
        state_dim: int,
        action_dim: int,
        depth_dtype: str = "uint8",
    ) -> None:
        if capacity < 2:
            raise ValueError("ReplayPool capacity must be >= 2")
        self.capacity = int(capacity)
        self.depth_dtype = depth_dtype
        dt = np.uint8 if depth_dtype == "uint8" else np.float16
        self.depth = np.zeros((capacity, *obs_shape), dtype=dt)
        self.state = np.zeros((capacity, state_dim), dtype=np.float32)
        self.action = np.zeros((capacity, action_dim), dtype=np.float32)
        self.reward = np.zeros(capacity, dtype=np.float32)
        self.terminated = np.zeros(capacity, dtype=bool)
        self.valid = np.zeros(capacity, dtype=bool)
        self.pos = 0  # next slot to write
        self.filled = 0  # slots ever written (<= capacity)
        self.size = 0  # valid transitions

    def __len__(self) -> int:
        return self.size

    def _encode(self, depth: np.ndarray) -> np.ndarray:
        if self.depth_dtype == "uint8":
            return np.clip(np.rint(depth * 255.0), 0, 255).astype(np.uint8)
        return depth.astype(np.float16)

    def _decode(self, raw: np.ndarray) -> np.ndarray:
        if self.depth_dtype == "uint8":
            return raw.astype(np.float32) * np.float32(1.0 / 255.0)
        return raw.astype(np.float32)

    def add(self, ep: EpisodeArrays) -> None:
        """Write one episode's frames contiguously (wrapping), invalidating overwritten transitions."""
        n = len(ep.valid)
        if n > self.capacity:
            raise ValueError(f"episode of {n} frames does not fit a pool of capacity {self.capacity}")
        if n == 0:
            return
        idx = (self.pos + np.arange(n)) % self.capacity
        prev = (self.pos - 1) % self.capacity  # its transition pointed at a frame we overwrite
        self.size -= int(self.valid[idx].sum()) + int(self.valid[prev] and prev not in idx)
        self.valid[prev] = self.valid[prev] and prev in idx
        self.depth[idx] = self._encode(ep.depth)
        self.state[idx] = ep.state
        self.action[idx] = ep.action
        self.reward[idx] = ep.reward
        self.terminated[idx] = ep.terminated
        v = ep.valid.copy()
        v[-1] = False  # the last frame has no successor in this write
        self.valid[idx] = v
        self.size += int(v.sum())
        self.pos = int((self.pos + n) % self.capacity)
        self.filled = min(self.capacity, self.filled + n)

    def sample_indices(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """n slot indices of valid transitions, uniform with replacement (rejection sampling)."""
        if self.size == 0:
            raise ValueError("cannot sample from an empty pool")
        out = np.empty(0, dtype=np.int64)
        while len(out) < n:
            cand = rng.integers(0, self.filled, size=2 * (n - len(out)) + 8)
            out = np.concatenate([out, cand[self.valid[cand]]])
        return out[:n]

    def gather(self, idx: np.ndarray, n_step: int = 1, gamma: float = 0.99) -> dict[str, np.ndarray]:
        """The transitions starting at slots ``idx`` as n-step transitions of their episodes.

        ``reward`` = sum_{k<m} gamma^k r_{t+k} and ``next_*`` = frame t+m, where m <= n_step stops
        early at the episode's end: a terminal step (``done`` = 1) or the last stored transition of
        the episode (a truncation: bootstrapped from its last frame); ``discount`` = gamma^m, the
        factor of the bootstrapped value. With n_step 1 that is the one-step transition (r_t, frame
        t+1, gamma). Transitions chain only along valid slots, which never cross into another episode.
        """
        cap = self.capacity
        reward = self.reward[idx].astype(np.float64)
        done = self.terminated[idx].copy()
        nxt = (idx + 1) % cap
        discount = np.full(len(idx), gamma, dtype=np.float64)
        alive = ~done
        for k in range(1, n_step):
            slot = (idx + k) % cap
            step = alive & self.valid[slot]
            if not step.any():
                break
            reward += np.where(step, gamma**k * self.reward[slot], 0.0)
            nxt = np.where(step, (slot + 1) % cap, nxt)
            discount = np.where(step, gamma ** (k + 1), discount)
            done = np.where(step, self.terminated[slot], done)
            alive = step & ~self.terminated[slot]
        return {
            "depth": self._decode(self.depth[idx]),
            "state": self.state[idx],
            "action": self.action[idx],
            "reward": reward.astype(np.float32),
            "next_depth": self._decode(self.depth[nxt]),
            "next_state": self.state[nxt],
            "done": done.astype(np.float32),
            "discount": discount.astype(np.float32),
        }

    def state_dict(self) -> dict[str, object]:
        """Tensors of the written slots plus counters (for checkpoints)."""
        f = self.filled
        return {
            "capacity": self.capacity,
            "depth_dtype": self.depth_dtype,
            "pos": self.pos,
            "filled": f,
            "size": self.size,
            "depth": torch.from_numpy(self.depth[:f].copy()),
            "state": torch.from_numpy(self.state[:f].copy()),
            "action": torch.from_numpy(self.action[:f].copy()),
            "reward": torch.from_numpy(self.reward[:f].copy()),
            "terminated": torch.from_numpy(self.terminated[:f].copy()),
            "valid": torch.from_numpy(self.valid[:f].copy()),
        }

    def load_state_dict(self, d: dict[str, object]) -> None:
        if int(d["capacity"]) != self.capacity or d["depth_dtype"] != self.depth_dtype:
            raise ValueError("pool checkpoint has a different capacity or depth dtype")
        f = int(d["filled"])
        for name in ("depth", "state", "action", "reward", "terminated", "valid"):
            arr = getattr(self, name)
            src = d[name].numpy()  # type: ignore[union-attr]
            if src.shape[1:] != arr.shape[1:]:
                raise ValueError(f"pool checkpoint field {name} has shape {src.shape}, pool {arr.shape}")
            arr[:f] = src
        self.valid[f:] = False  # slots past `filled` are never read; leave their pages untouched
        self.pos, self.filled, self.size = int(d["pos"]), f, int(d["size"])


class DualPool:
    """DEBP: episodes that reached the safety zone go to ``success``, the rest to ``failure``.

    ``sample`` draws round(success_fraction * n) transitions from the success pool and the rest from
    the failure pool; while one pool is empty the whole batch comes from the other. ``mode="single"``
    (EBP ablation) keeps every episode in one pool of the summed capacity.
    """

    def __init__(
        self,
        mode: str,
        success_fraction: float,
        success_capacity: int,
        failure_capacity: int,
        obs_shape: tuple[int, ...],
        state_dim: int,
        action_dim: int,
        depth_dtype: str = "uint8",
    ) -> None:
        self.mode = mode
        self.success_fraction = float(success_fraction)
        args = (obs_shape, state_dim, action_dim, depth_dtype)
        if mode == "single":
            self.pools = {"all": ReplayPool(success_capacity + failure_capacity, *args)}
        else:
            self.pools = {
                "success": ReplayPool(success_capacity, *args),
                "failure": ReplayPool(failure_capacity, *args),
            }

    def __len__(self) -> int:
        return sum(len(p) for p in self.pools.values())

    def sizes(self) -> dict[str, int]:
        return {k: len(p) for k, p in self.pools.items()}

    def add(self, ep: EpisodeArrays, success: bool) -> str:
        """Route an episode; return the pool name it went to."""
        name = "all" if self.mode == "single" else ("success" if success else "failure")
        self.pools[name].add(ep)
        return name

    def split(self, n: int) -> dict[str, int]:
        """How many of n samples each pool provides."""
        if self.mode == "single":
            return {"all": n}
        s, f = len(self.pools["success"]), len(self.pools["failure"])
        if s == 0:
            return {"success": 0, "failure": n}
        if f == 0:
            return {"success": n, "failure": 0}
        k = round(self.success_fraction * n)
        return {"success": k, "failure": n - k}

    def sample(self, n: int, rng: np.random.Generator, n_step: int = 1,
               gamma: float = 0.99) -> dict[str, torch.Tensor]:
        """A batch of n (n_step-) transitions as float32 tensors (depth (n, 1, S, S), ...;
        ReplayPool.gather)."""
        parts = []
        for name, k in self.split(n).items():
            if k:
                pool = self.pools[name]
                parts.append(pool.gather(pool.sample_indices(k, rng), n_step, gamma))
        return {key: torch.from_numpy(np.concatenate([p[key] for p in parts])) for key in parts[0]}

    def state_dict(self) -> dict[str, object]:
        return {"mode": self.mode, "pools": {k: p.state_dict() for k, p in self.pools.items()}}

    def load_state_dict(self, d: dict[str, object]) -> None:
        if d["mode"] != self.mode:
            raise ValueError(f"buffer checkpoint is mode {d['mode']!r}, learner uses {self.mode!r}")
        for k, p in self.pools.items():
            p.load_state_dict(d["pools"][k])  # type: ignore[index]
