"""Finished episodes waiting for the learner, learned one at a time on one worker thread (ROS-free).

trainer_node's simulators finish episodes while the learner works on an earlier one: each goes into
the queue with its owner (the simulator) and whether that simulator already flies on without waiting
(``detached``: learn_while_flying). ``work(episode, number)`` runs on the worker; the driver polls
``take_done`` from its own thread and starts the next job.
"""

from __future__ import annotations

import concurrent.futures
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any


@dataclass
class Job:
    owner: Any
    episode: Any
    detached: bool
    future: concurrent.futures.Future | None = None


class LearnQueue:
    """Episodes in, one ``work`` call at a time on ``worker``; ``wake()`` runs (on the worker thread)
    when a job ends."""

    def __init__(self, worker: concurrent.futures.Executor, work: Callable[[Any, int], Any],
                 wake: Callable[[], None]) -> None:
        self._worker, self._work, self._wake = worker, work, wake
        self._waiting: deque[Job] = deque()
        self.running: Job | None = None

    def put(self, owner: Any, episode: Any, detached: bool) -> None:
        self._waiting.append(Job(owner, episode, detached))

    def pending(self, owner: Any) -> bool:
        """An episode of ``owner`` is waiting or being learned."""
        return (self.running is not None and self.running.owner is owner) or any(
            job.owner is owner for job in self._waiting)

    @property
    def busy(self) -> bool:
        return self.running is not None or bool(self._waiting)

    def start_next(self, number: int) -> None:
        """Submit the oldest waiting episode, as the run's episode ``number``, if none is running."""
        if self.running is None and self._waiting:
            job = self.running = self._waiting.popleft()
            job.future = self._worker.submit(self._work, job.episode, number)
            job.future.add_done_callback(lambda _f: self._wake())

    def take_done(self, wait: bool = False) -> tuple[Job, Any, BaseException | None] | None:
        """The running job once it is done (``wait``: wait for it) with its result or its exception."""
        job = self.running
        if job is None or job.future is None or not (wait or job.future.done()):
            return None
        self.running = None
        try:
            return job, job.future.result(), None
        except Exception as exc:
            return job, None, exc
