"""The loop declared once (components.cores.wiring) and what reads it."""

import pytest

from antenna_testbed.components.design import linear
from antenna_testbed.components.cores.loop import ClosedLoop
from antenna_testbed.components.cores.wiring import RATE_LOOP, RATE_OPEN, TESTBED, Link, Wiring, WiringError
from antenna_testbed.orchestrator.studies import scenarios
from antenna_testbed.orchestrator.engine import system


def test_the_testbed_wiring_is_the_papers_loop():
    assert TESTBED.order == ("Plant", "PositionController", "RateLoop", "Backlash")
    assert TESTBED.source("RateLoop", "rate_feedback") == Link("Plant", "motor_rate", "RateLoop", "rate_feedback")
    assert TESTBED.source("Plant", "disturbance_torque") is None          # driven from outside (0 here)
    assert TESTBED.command == ("PositionController", "position_command")


def test_jacobi_delays_are_one_per_feedthrough_component_on_the_loop():
    assert RATE_LOOP.jacobi_delays("Plant", "Plant") == 2                 # RateLoop, Backlash
    assert TESTBED.path("PositionController", "Plant") == ("PositionController", "RateLoop", "Backlash", "Plant")
    assert TESTBED.jacobi_delays("PositionController", "Plant") == 2      # + the PositionController itself: 3


def test_opening_a_link_makes_its_input_the_command():
    assert RATE_LOOP.command == ("RateLoop", "rate_command")
    assert RATE_OPEN not in RATE_LOOP.links and len(RATE_LOOP.links) == len(TESTBED.links) - 1
    with pytest.raises(WiringError, match=r"no link Plant.motor_rate -> Backlash.torque_command"):
        TESTBED.opened(("Plant", "motor_rate", "Backlash", "torque_command"))


@pytest.mark.parametrize("links, order, fragment", [
    ((Link("Plant", "motor_speed", "RateLoop", "rate_feedback"),), None, r"Plant has no output 'motor_speed'; outputs: "),
    ((Link("Plant", "motor_rate", "RateLoop", "feedback"),), None, r"RateLoop has no input 'feedback'; inputs: "),
    ((Link("Plant", "motor_rate", "RateLoop", "rate_feedback"), Link("Plant", "antenna_rate", "RateLoop", "rate_feedback")),
     None, r"RateLoop.rate_feedback is fed twice"),
    ((Link("Plant", "motor_rate", "Wind", "speed"),), None, r"names 'Wind', not a component"),
    ((), ("Plant", "RateLoop", "PositionController", "Backlash"),
     r"RateLoop needs PositionController's rate_command in the same sample but comes first"),
])
def test_a_wiring_that_cannot_be_is_refused_with_the_reason(links, order, fragment):
    wiring = Wiring("broken", order or TESTBED.order, TESTBED.links[:1] + tuple(links) if links else TESTBED.links,
                    TESTBED.command)
    with pytest.raises(WiringError, match=fragment):
        wiring.check()


def test_the_package_writer_and_the_scenarios_read_the_wiring():
    assert tuple(system.CONNECTIONS) == TESTBED.links
    assert list(system.default_system().components) == list(TESTBED.order)
    assert scenarios.RATE_OPEN == RATE_OPEN and scenarios.RATE_INPUT == "RateLoop.rate_command"


def test_the_linear_model_reads_its_structure_from_the_wiring(monkeypatch):
    assert linear.STRUCTURE == linear.EXPECTED
    other = Wiring("other", TESTBED.order, tuple(
        Link("Plant", "antenna_rate", k.target, k.input) if k.input == "rate_feedback" else k for k in TESTBED.links),
        TESTBED.command).check()
    monkeypatch.setattr(linear, "TESTBED", other)
    with pytest.raises(linear.LinearModelError, match=r"rate feedback is 'antenna_rate' in components.cores.wiring, "
                                                     r"the matrices assume 'motor_rate'"):
        linear._structure()


def test_the_closed_loop_is_written_from_the_wiring():
    loop = ClosedLoop()
    assert [name for name, *_ in loop.stages] == list(TESTBED.order)
    assert "cores['RateLoop'].signals(s" in loop.source            # one line per call, from the links
    assert loop.signal_names()[-4:] == ["rate_command", "torque_command", "torque_command_1", "torque_command_2"]
    with pytest.raises(ValueError, match=r"unknown component\(s\) Wind; allowed: Plant, PositionController"):
        ClosedLoop({"Wind": {}})


def test_the_benchmark_profile_steps_the_loop_the_closed_loop_steps():
    from antenna_testbed.benchmarks.bench import profile_components

    scenario = scenarios.get("large-step")
    kept = []
    profile = profile_components(scenario, 1.0, keep=kept)
    assert set(profile) == {f"{n}.{c}" for n in TESTBED.order for c in ("signals", "step")} | {
        "sum", "total with timing", "timing, per call"}
    # the timing is measured and taken off (the figures themselves are one machine's: never asserted)
    assert profile["timing, per call"] > 0
    assert 0 <= profile["sum"] <= profile["total with timing"]
    reference = ClosedLoop()
    reference.run((scenario.samples(1.0)[1] / scenarios.DEG).tolist())
    assert kept[0].plant.x == reference.plant.x                       # the same numbers, bit for bit
