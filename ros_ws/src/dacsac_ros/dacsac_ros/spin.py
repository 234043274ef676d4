"""The resilient spin loop of every dacsac node's main().

``run_node(factory, name)`` is a whole main(): init rclpy, build the node (a ValueError or a
ParameterException from the constructor is an invalid parameter: logged as fatal, exit code 2), spin
until Ctrl-C / SIGTERM / rclpy.shutdown, then close the node and shut the context down (exit code 0).

``spin(node)`` keeps serving when a callback raises: the traceback is logged as an error and the
executor spins again, so one bad message never takes a node down. KeyboardInterrupt and
ExternalShutdownException end it cleanly, and so does an exception raised while the context is
already shutting down.

The executor is ``rclpy.experimental.EventsExecutor`` unless ``events=False`` or
DACSAC_EXECUTOR=single in the environment: it dispatches callbacks from C++ and costs far less per
message than SingleThreadedExecutor (`dacsac bench ros`, docs/benchmarks.md); both run one callback
at a time, so a node's callbacks never race. The loop calls
``spin_once`` with a timeout rather than ``spin()``: in rclpy 7.1.5 (the PyPI wheels)
``EventsExecutor.spin()`` busy-waits without ever dispatching a callback, while ``spin_once`` works,
and for SingleThreadedExecutor ``spin()`` is that same loop.
"""

from __future__ import annotations

import os
import signal
import threading
import traceback
from collections.abc import Callable
from typing import Any

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.logging import get_logger
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

EXECUTOR_ENV = "DACSAC_EXECUTOR"
EXECUTORS = ("single", "events")
DEFAULT_EXECUTOR = "events"
SPIN_TIMEOUT_S = 0.5  # how long one spin_once waits; bounds how late a shutdown is noticed


def events_requested(events: bool | None = None) -> bool:
    """``events`` if given, else DACSAC_EXECUTOR (single | events; unset = DEFAULT_EXECUTOR)."""
    if events is not None:
        return bool(events)
    choice = os.environ.get(EXECUTOR_ENV, "").strip().lower() or DEFAULT_EXECUTOR
    if choice not in EXECUTORS:
        raise ValueError(f"{EXECUTOR_ENV} must be one of {EXECUTORS}, got {choice!r}")
    return choice == "events"


def make_executor(events: bool | None = None, context: Any = None) -> Executor:
    """A single-threaded executor: EventsExecutor when requested, else SingleThreadedExecutor."""
    if events_requested(events):
        from rclpy.experimental import EventsExecutor  # experimental API: imported only when asked for

        return EventsExecutor(context=context)
    return SingleThreadedExecutor(context=context)


def _context_ok(node: Node) -> bool:
    return node.context.ok()


def spin(node: Node, executor: Executor | None = None, logger: Any = None,
         until: Callable[[], bool] | None = None, timeout_s: float = SPIN_TIMEOUT_S) -> None:
    """Spin ``node`` until shutdown (or ``until()`` is true); a callback's exception is logged and
    spinning goes on."""
    logger = logger or node.get_logger()
    own = executor is None
    executor = executor or make_executor(context=node.context)
    executor.add_node(node)
    try:
        while _context_ok(node) and not (until is not None and until()):
            try:
                executor.spin_once(timeout_sec=timeout_s)
            except (KeyboardInterrupt, ExternalShutdownException):
                break
            except Exception:  # a callback failed: log it and keep serving, never die on a message
                if not _context_ok(node):
                    break  # shutting down (SIGINT/SIGTERM) while a callback ran
                logger.error("callback raised; continuing:\n" + traceback.format_exc())
    finally:
        executor.remove_node(node)
        if own:
            executor.shutdown()


def run_node(
    factory: Callable[[], Node],
    name: str,
    args: list[str] | None = None,
    *,
    events: bool | None = None,
    close: Callable[[Node], int | None] | None = None,
    done: Callable[[Node], bool] | None = None,
    own_signals: bool = False,
    timeout_s: float = SPIN_TIMEOUT_S,
) -> int:
    """A node's whole main(): 0 after a clean shutdown (or what ``close(node)`` returns), 2 for an
    invalid parameter. ``done(node)``: spinning ends when it is true. ``own_signals``: SIGINT and
    SIGTERM only end the spinning, rclpy's context stays up for ``close`` (a node that saves its state
    on the way out)."""
    stop = threading.Event()
    if own_signals:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda _signum, _frame: stop.set())
    else:
        rclpy.init(args=args)
    logger = get_logger(name)
    try:
        use_events = events_requested(events)
        node = factory()
    except (ValueError, TypeError, ParameterException) as exc:
        logger.fatal(f"invalid parameter: {exc}")
        rclpy.try_shutdown()
        return 2
    executor = None
    code: int | None = None
    try:
        executor = make_executor(use_events, context=node.context)
        spin(node, executor, logger, until=lambda: stop.is_set() or (done is not None and done(node)),
             timeout_s=timeout_s)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        try:
            if close is not None:
                code = close(node)
        finally:
            if executor is not None:
                executor.shutdown()
            node.destroy_node()
            rclpy.try_shutdown()
    return 0 if code is None else int(code)
