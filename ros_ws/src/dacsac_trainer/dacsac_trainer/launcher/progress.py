"""The trainer's progress lines (``DACSAC_PROGRESS {json}``) and the tqdm bar drawn from them."""

from __future__ import annotations

import contextlib
import json
import sys
import threading
from typing import Any

from dacsac_trainer.trainer_report import PROGRESS_PREFIX

__all__ = ["PROGRESS_PREFIX", "ProgressView", "parse_progress"]


def parse_progress(line: str) -> dict[str, Any] | None:
    """The JSON object of a trainer progress line (anywhere in the line, after the log prefix)."""
    idx = line.find(PROGRESS_PREFIX)
    if idx < 0:
        return None
    try:
        obj = json.loads(line[idx + len(PROGRESS_PREFIX):])
    except json.JSONDecodeError:
        return None
    return obj if isinstance(obj, dict) else None


class ProgressView:
    """A tqdm bar over episodes, fed from the trainer's progress lines."""

    def __init__(self, total: int, enabled: bool = True, initial: int = 0) -> None:
        self.total = total
        self.last: dict[str, Any] = {}
        self.lock = threading.Lock()
        self.bar = None
        if enabled:
            from tqdm import tqdm

            self.bar = tqdm(total=total, initial=initial, unit="ep", desc="ros-train", dynamic_ncols=True,
                            file=sys.stderr)

    def update(self, progress: dict[str, Any]) -> None:
        with self.lock:
            self.last = progress
            if self.bar is None:
                return
            episode = int(progress.get("episode", self.bar.n))
            if episode > self.bar.n:
                self.bar.update(episode - self.bar.n)
            post = {}
            for key, fmt in (("success_rate", "{:.0%}"), ("reward", "{:.1f}"), ("transitions", "{}"),
                             ("version", "{}")):
                if key in progress and progress[key] is not None:
                    with contextlib.suppress(TypeError, ValueError):
                        post[{"success_rate": "succ", "reward": "R", "transitions": "steps",
                              "version": "v"}[key]] = fmt.format(progress[key])
            self.bar.set_postfix(post, refresh=True)

    def write(self, text: str) -> None:
        if self.bar is not None:
            self.bar.write(text, file=sys.stderr)
        else:
            print(text, file=sys.stderr)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
