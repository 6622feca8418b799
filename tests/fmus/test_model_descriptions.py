"""The FMUs' model descriptions: valid, with units, descriptions and true dependencies."""

import zipfile
from xml.etree import ElementTree as ET

import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from antenna_testbed.components.fmu.build import MODELS
from antenna_testbed.components.cores.wiring import CORES

ALL = tuple(MODELS)
"""The six FMUs testbed build builds: the default system's four, LQGRateLoop and Wind (issue 12)."""

# outputs that depend directly on inputs (direct feedthrough), as the cores compute them
FEEDTHROUGH = {
    "Plant": {name: set() for name in (
        "encoder_position", "antenna_position", "antenna_rate", "antenna_acceleration", "motor_rate",
        "motor_position_1", "motor_position_2", "motor_current_1", "motor_current_2",
        "mesh_torque_1", "mesh_torque_2")},
    "RateLoop": {"torque_command": {"rate_command", "rate_feedback"}},
    "PositionController": {
        "rate_command": {"position_command", "encoder_position"},
        "servo_error": {"position_command", "encoder_position"},
        "feedforward_rate": {"position_command"},
        "preprocessed_command": {"position_command"},
    },
    "Backlash": {"torque_command_1": {"torque_command"}, "torque_command_2": {"torque_command"},
                 "countertorque": set()},
    "LQGRateLoop": {"torque_command": {"rate_command", "rate_feedback"}, "rate_estimate": {"rate_feedback"},
                    "disturbance_estimate": {"rate_feedback"}},
    "Wind": {"disturbance_torque": set(), "wind_speed": set()},
}


@pytest.mark.parametrize("name", ALL)
def test_fmpy_validation_finds_no_problem(fmus_dir, name):
    assert validate_fmu(str(fmus_dir / f"{name}.fmu")) == []


@pytest.mark.parametrize("name", ALL)
def test_every_variable_has_a_description_and_every_real_a_defined_unit(fmus_dir, name):
    md = read_model_description(str(fmus_dir / f"{name}.fmu"))
    defined = {u.name for u in md.unitDefinitions}
    for v in md.modelVariables:
        assert v.description, f"{name}.{v.name} has no description"
        if v.type == "Real":
            assert v.unit in defined, f"{name}.{v.name} has unit {v.unit!r}, not in UnitDefinitions"


@pytest.mark.parametrize("name", ALL)
def test_outputs_declare_exactly_the_inputs_they_depend_on(fmus_dir, name):
    md = read_model_description(str(fmus_dir / f"{name}.fmu"))
    declared = {u.variable.name: {d.name for d in (u.dependencies or [])} for u in md.outputs}
    assert declared == FEEDTHROUGH[name]


@pytest.mark.parametrize("name", ALL)
def test_the_fmus_ports_are_their_cores_ports_in_order(fmus_dir, name):
    """components.cores.wiring links the cores' declared ports: the FMU has the same ones, in the same
    order, and an output feeds through exactly when the core says it does."""
    md = read_model_description(str(fmus_dir / f"{name}.fmu"))
    core = CORES[name]
    assert tuple(v.name for v in md.modelVariables if v.causality == "input") == core.INPUTS
    assert tuple(v.name for v in md.modelVariables if v.causality == "output") == core.OUTPUTS
    assert any(FEEDTHROUGH[name].values()) == core.FEEDTHROUGH


def test_angles_are_radians_shown_in_degrees(fmus_dir):
    md = read_model_description(str(fmus_dir / "Plant.fmu"))
    v = {x.name: x for x in md.modelVariables}
    assert v["encoder_position"].unit == "rad" and v["encoder_position"].displayUnit == "deg"
    rad = [u for u in md.unitDefinitions if u.name == "rad"][0]
    assert rad.displayUnits[0].name == "deg"
    assert rad.displayUnits[0].factor == pytest.approx(57.29577951308232, rel=1e-15)


@pytest.mark.parametrize("name", ALL)
def test_any_step_is_declared_and_the_default_experiment_is_5ms(fmus_dir, name):
    with zipfile.ZipFile(fmus_dir / f"{name}.fmu") as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    assert root.find("CoSimulation").get("canHandleVariableCommunicationStepSize") == "true"
    assert float(root.find("DefaultExperiment").get("stepSize")) == 0.005
    # schema order: UnitDefinitions right after CoSimulation
    tags = [c.tag for c in root]
    assert tags.index("UnitDefinitions") == tags.index("CoSimulation") + 1


@pytest.mark.parametrize("name", ALL)
def test_initial_unknowns_depend_on_the_outputs_inputs_and_the_parameters(fmus_dir, name):
    """Without a dependencies list an initial unknown depends on every known, which makes an
    algebraic loop of the FMUs at initialization. In Initialization Mode the knowns are
    the inputs and the variables with initial="exact" (FMI 2.0, 2.2.8; the Reference FMUs list
    parameters there too): the same inputs as at a communication point, and the parameters."""
    md = read_model_description(str(fmus_dir / f"{name}.fmu"))
    params = {v.name for v in md.modelVariables if v.causality == "parameter"}
    initial = {u.variable.name: u.dependencies for u in md.initialUnknowns}
    assert set(initial) == set(FEEDTHROUGH[name])
    for output, deps in initial.items():
        assert deps is not None, f"{name}.{output}: no dependencies list (= depends on everything)"
        names = {d.name for d in deps}
        assert {n for n in names if n not in params} == FEEDTHROUGH[name][output]
        assert names & params == params
