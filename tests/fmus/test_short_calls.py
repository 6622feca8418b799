"""The FMUs' binary calls the slave's Python code itself for the stepping loop's three calls
(components/fmu/native/fmu_binary.c, point 6) and takes every other call the usual way, through its
bridge to the slave's FMI methods.

The FMU runs in this process (fmpy loads it here), so its package can be watched: a call the
binary makes short never reaches the slave's usual entry point, one it hands on does.
"""

import sys
import zipfile

import pytest

from tests.fmus.test_runtime import Driven


@pytest.fixture
def rate_loop(fmus_dir):
    d = Driven(fmus_dir / "RateLoop.fmu", instance="watched")
    with zipfile.ZipFile(fmus_dir / "RateLoop.fmu") as z:
        entry = z.read("resources/slavemodule.txt").decode().strip()
    package = entry[:-len("_fmu")]
    cls = getattr(sys.modules[f"{package}.fmu.slaves.rate_loop_fmu"], "RateLoop")
    calls = []
    originals = {}
    for name in ("get_real", "set_real", "do_step"):
        originals[name] = getattr(cls, name)

        def watched(self, *args, _name=name):
            calls.append(_name)
            return originals[_name](self, *args)
        setattr(cls, name, watched)
    yield d, calls
    for name, f in originals.items():
        setattr(cls, name, f)
    d.fmu.terminate()
    d.fmu.freeInstance()


def test_the_stepping_loops_calls_are_short_and_give_the_usual_numbers(rate_loop):
    d, calls = rate_loop
    outputs = [v.valueReference for v in d.md.modelVariables if v.causality == "output"]
    d.set(rate_command=0.01, rate_feedback=0.002)
    short = d.fmu.getReal(outputs)
    d.fmu.doStep(0.0, 0.005)
    assert calls == []                                        # none reached the usual path
    d.set(rate_command=0.01, rate_feedback=0.002)
    assert d.fmu.getReal(outputs) == short                    # the same inputs: the same output
    assert d.fmu.getReal([d.vr["k_rate"]]) == [1.2]           # a parameter: the usual call
    assert calls == ["get_real"]
    d.fmu.reset()                                             # the binary makes a new Python instance:
    d.start()                                                 # its short calls are taken too
    d.set(rate_command=0.01, rate_feedback=0.002)
    assert d.fmu.getReal(outputs) == short
    d.fmu.doStep(0.0, 0.005)
    assert calls == ["get_real"]


def test_what_a_short_call_cannot_do_goes_the_usual_way_with_its_reason(rate_loop):
    d, calls = rate_loop
    d.refused("setReal", [d.vr["rate_command"]], [float("nan")])      # refused by the usual set_real
    assert calls == ["set_real"]
    said = d.refused("doStep", 1.0, 0.005)                    # not where the instance is: the usual do_step
    assert calls[-1] == "do_step" and "this instance is at t = 0.0 s" in said
    d.fmu.doStep(0.0, 0.001)                                  # another step size: accepted the usual way
    assert calls[-1] == "do_step" and len(calls) == 3
