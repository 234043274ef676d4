"""dacsac collect's reset driver (bags/collector.py) against simulators that misbehave: a reset that is
never answered times out and is retried a bounded number of times, a refused one likewise, and then
the run stops with a message naming the simulator, instead of waiting or retrying for ever."""

from __future__ import annotations

import time

import pytest
import rclpy
from dacsac_interfaces.srv import Reset
from dacsac_trainer.bags.collector import Collector
from node_procs import Participant


def _collector(test: Participant, sim: Participant, **kwargs) -> Collector:
    col = Collector(test.node, ["sim0"], episodes=2, relay=False, noise=0.0, random_share=0.0, seed=3,
                    world="env1", order="", **kwargs)
    test.spin_until(lambda: col.clients["sim0"].service_is_ready(), 30, "the reset service")
    sim.spin_for(0.1)
    return col


@pytest.mark.ros
def test_an_unanswered_reset_times_out_and_is_retried_then_the_run_stops(ros_env: dict[str, str]) -> None:
    domain = int(ros_env["ROS_DOMAIN_ID"])
    sim, test = Participant(domain, "sim_node", "/sim0"), Participant(domain, "collector", "/")
    calls: list[int] = []
    never = rclpy.task.Future()

    async def swallow(request, response):  # takes each request and never answers it
        calls.append(int(request.seed))
        await never
        return response

    sim.node.create_service(Reset, "reset", swallow)
    try:
        col = _collector(test, sim, reset_timeout_s=0.3, reset_retries=2)
        col.start_next(col.sims["sim0"])
        gave_up = r"\[sim0\] reset failed 3 time\(s\) in a row; last: no answer"
        with pytest.raises(RuntimeError, match=gave_up):
            deadline = time.monotonic() + 30
            while time.monotonic() < deadline:
                sim.spin_for(0.05)
                test.spin_for(0.05)
                col.check_resets(time.monotonic())
        assert col.started == 1 and not col.done
        assert calls and calls[0] == 3  # the first reset carries the simulator's seed
    finally:
        test.close()
        sim.close()


@pytest.mark.ros
def test_refused_resets_are_retried_a_bounded_number_of_times(ros_env: dict[str, str]) -> None:
    domain = int(ros_env["ROS_DOMAIN_ID"])
    sim, test = Participant(domain, "sim_node", "/sim0"), Participant(domain, "collector", "/")
    calls: list[int] = []

    def refuse(request, response):
        calls.append(int(request.seed))
        response.accepted, response.message = False, "world 'atlantis' is not a shipped world"
        return response

    sim.node.create_service(Reset, "reset", refuse)
    try:
        col = _collector(test, sim, reset_timeout_s=10.0, reset_retries=1)
        col.start_next(col.sims["sim0"])
        deadline = time.monotonic() + 30
        while col.failure is None and time.monotonic() < deadline:
            sim.spin_for(0.05)
            test.spin_for(0.05)
        assert col.failure is not None and "[sim0] reset failed 2 time(s)" in col.failure
        assert "atlantis" in col.failure and len(calls) == 2
        assert calls == [3, 3]  # a retry of the first reset keeps its seed
    finally:
        test.close()
        sim.close()
