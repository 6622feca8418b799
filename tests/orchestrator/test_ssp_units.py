"""SSP 1.0 unit conversion on connections: connectors of different units convert through their
ssc:BaseUnit definitions, an ssc:LinearTransformation applies, and what cannot be converted is
refused in one line naming the connection.

The packages here are copies of fmus/testbed.ssp whose SystemStructure.ssd is edited. The
position controller is scale-free in its angles (every angle it compares is compared with an
angle parameter), so the same FMU run with its angle parameters, its command and its encoder
input in degrees computes its outputs in degrees: declared so in the SSD (encoder_position in
deg, rate_command in deg/s), the master converts the two connections into and out of it, and
the rest of the loop runs as in the unmodified package. In 64ths of a radian (a unit whose
factor is a power of two, so that each conversion is exact in binary floating point) the run is
the unmodified package's to the bit; in degrees, to the rounding of 180/pi.
"""

import ctypes
import math
import zipfile
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from antenna_testbed.components.cores.parameters import JACOBI_STABLE, by_component, defaults
from antenna_testbed.components.cores.units import DEG
from antenna_testbed.orchestrator.studies import scenarios
from antenna_testbed.orchestrator.engine.errors import SystemFileError
from antenna_testbed.orchestrator.engine.master import Master, calls, plan
from antenna_testbed.orchestrator.engine.system import NS, Conversion, derive_ssp, read_ssp

Q = lambda prefix, tag: f"{{{NS[prefix]}}}{tag}"
ENCODER = ("Plant", "encoder_position", "PositionController", "encoder_position")
RATE = ("PositionController", "rate_command", "RateLoop", "rate_command")
UNITS = {"deg": {"rad": "1", "factor": repr(DEG)}, "deg/s": {"rad": "1", "s": "-1", "factor": repr(DEG)},
         "rad64": {"rad": "1", "factor": "0.015625"}, "rad64/s": {"rad": "1", "s": "-1", "factor": "0.015625"},
         "m": {"m": "1"}}
SCALES = {"deg": 1 / DEG, "rad64": 64.0}
"""An angle in rad is this many of the unit: degrees, and 64ths of a radian (0.9 deg, exact in binary)."""
PC_ANGLES = {"encoder_position": "", "rate_command": "/s", "servo_error": "", "feedforward_rate": "/s",
             "preprocessed_command": ""}
"""The position controller's angle connectors: an angle or an angular rate."""


def edited(ssp, dest, connectors=None, units=UNITS, connections=None):
    """A copy of ``ssp`` whose SSD gives ``connectors`` ({(component, connector): unit}) other units,
    defines ``units`` ({name: ssc:BaseUnit attributes}) and edits ``connections`` ({(a, ac, b, bc):
    edit(element)})."""
    with zipfile.ZipFile(ssp) as z:
        root = ET.fromstring(z.read("SystemStructure.ssd"))
        members = [(i, z.read(i)) for i in z.infolist() if i.filename != "SystemStructure.ssd"]
    for comp in root.iter(Q("ssd", "Component")):
        for conn in comp.iter(Q("ssd", "Connector")):
            unit = (connectors or {}).get((comp.get("name"), conn.get("name")))
            if unit:
                conn.find("ssc:Real", NS).set("unit", unit)
    table = root.find("ssd:Units", NS)
    for name, base in units.items():
        ET.SubElement(ET.SubElement(table, Q("ssc", "Unit"), {"name": name}), Q("ssc", "BaseUnit"), base)
    for c in root.iter(Q("ssd", "Connection")):
        key = (c.get("startElement"), c.get("startConnector"), c.get("endElement"), c.get("endConnector"))
        if key in (connections or {}):
            connections[key](c)
    with zipfile.ZipFile(dest, "w") as out:
        out.writestr("SystemStructure.ssd", ET.tostring(root, encoding="UTF-8", xml_declaration=True))
        for info, data in members:
            out.writestr(info, data)
    return dest


def in_degrees(ssp, dest, unit="deg", **kw):
    """The package with the position controller's angle connectors in ``unit`` (deg, rad64)."""
    return edited(ssp, dest, {("PositionController", k): unit + per for k, per in PC_ANGLES.items()}, **kw)


def linear(factor=None, offset=None, suppress=None):
    """An edit that gives a connection an ssc:LinearTransformation (and suppressUnitConversion)."""
    def edit(c):
        attrib = {k: repr(v) for k, v in (("factor", factor), ("offset", offset)) if v is not None}
        ET.SubElement(c, Q("ssc", "LinearTransformation"), attrib)
        if suppress is not None:
            c.set("suppressUnitConversion", suppress)
    return edit


def angle_parameters(scale, params=None):
    """The position controller's angle parameters ``scale`` times their SI values (over ``params``)."""
    pc = {**defaults("PositionController"), **(params or {}).get("PositionController", {})}
    for name in ("e_i_max", "v_max", "a_max", "e_o"):
        pc[name] = pc[name] * scale
    return {**(params or {}), "PositionController": pc}


def run(ssp, name, params=None, algorithm="gauss-seidel", unit=None, stop=None):
    """A scenario's run; with ``unit`` (deg, rad64), the position controller's angles in that unit."""
    s = scenarios.get(name)
    t, u = s.samples(stop)
    if unit:
        params, u = angle_parameters(SCALES[unit], params), u * SCALES[unit]
    with Master(ssp, params, algorithm=algorithm) as m:
        return m.run(t[-1], {s.input: u})


def differences(got, want, unit=None):
    """{column: largest difference of two runs, relative to the column's largest value}; the position
    controller's outputs of ``got`` are in ``unit``."""
    out = {}
    for col in want.columns:
        g, w = got[col], want[col]
        if col.startswith("PositionController.") and unit:
            g = g / SCALES[unit]
        scale = np.max(np.abs(w))
        out[col] = np.max(np.abs(g - w)) / scale if scale else np.max(np.abs(g))
    return out


def worst(got, want, unit=None):
    out = differences(got, want, unit)
    return max(out.values()), max(out, key=out.get)


# ---------------------------------------------------------------- reading
def test_connectors_of_different_units_convert_through_their_base_units(ssp, tmp_path):
    system = read_ssp(in_degrees(ssp, tmp_path / "deg.ssp"))
    convs = {tuple(c): system.conversions.get(tuple(c)) for c in system.connections}
    assert convs[ENCODER].factor == pytest.approx(180 / math.pi, rel=1e-15) and convs[ENCODER].offset == 0.0
    assert convs[RATE].factor == pytest.approx(math.pi / 180, rel=1e-15) and convs[RATE].offset == 0.0
    assert "rad to deg" in convs[ENCODER].text and "deg/s to rad/s" in convs[RATE].text
    assert sum(c is not None for c in convs.values()) == 2
    # the unmodified package converts nothing
    assert read_ssp(ssp).conversions == {}


def test_an_offset_converts_as_the_standard_says(ssp, tmp_path):
    """SI = factor * value + offset on each side: into the input, (f_a v + o_a - o_b) / f_b."""
    units = {"mNm": {"kg": "1", "m": "2", "s": "-2", "factor": "0.001"},
             "odd": {"kg": "1", "m": "2", "s": "-2", "factor": "4", "offset": "3"}}
    link = ("RateLoop", "torque_command", "Backlash", "torque_command")
    pkg = edited(ssp, tmp_path / "o.ssp", {link[:2]: "mNm", link[2:]: "odd"}, units=units)
    conv = read_ssp(pkg).conversions[link]
    assert (conv.factor, conv.offset) == (0.001 / 4, -3 / 4)


def test_a_linear_transformation_applies_after_the_unit_conversion(ssp, tmp_path):
    """SSP 1.0: the unit conversion first (unless suppressUnitConversion), then target = factor *
    source + offset on the value in the input's unit."""
    both = read_ssp(in_degrees(ssp, tmp_path / "a.ssp", connections={ENCODER: linear(2.0, 1.0)}))
    conv = both.conversions[ENCODER]
    assert conv.factor == pytest.approx(2 * 180 / math.pi, rel=1e-15) and conv.offset == 1.0
    assert "rad to deg, then ssc:LinearTransformation factor 2.0 offset 1.0" in conv.text
    alone = read_ssp(in_degrees(ssp, tmp_path / "b.ssp", connections={ENCODER: linear(2.0, 1.0, "true")}))
    conv = alone.conversions[ENCODER]
    assert (conv.factor, conv.offset) == (2.0, 1.0)
    # suppressed, and no transformation: the value passes unchanged
    none = read_ssp(in_degrees(ssp, tmp_path / "c.ssp", connections={ENCODER: lambda c: c.set(
        "suppressUnitConversion", "true")}))
    assert ENCODER not in none.conversions


def test_one_unit_on_both_sides_needs_no_definition(ssp, tmp_path):
    """Both connectors in 'furlong' (defined nowhere): nothing to convert, as before."""
    pkg = edited(ssp, tmp_path / "f.ssp", {ENCODER[:2]: "furlong", ENCODER[2:]: "furlong"}, units={})
    assert read_ssp(pkg).conversions == {}


def test_a_copy_of_a_converting_package_converts_alike(ssp, tmp_path):
    """derive_ssp writes the FMUs' own units on the connectors, and each connection's conversion as
    a linear transformation with suppressUnitConversion."""
    src = in_degrees(ssp, tmp_path / "deg.ssp")
    copy = derive_ssp(src, tmp_path / "copy.ssp")
    with zipfile.ZipFile(copy) as z:
        assert b"LinearTransformation" in z.read("SystemStructure.ssd")
    want, got = read_ssp(src).conversions, read_ssp(copy).conversions
    assert len(want) == 2
    assert {k: (v.factor, v.offset) for k, v in got.items()} == {k: (v.factor, v.offset) for k, v in want.items()}


def test_a_package_with_conversions_pickles_with_them(ssp, tmp_path):
    """A sweep hands the system to Dask workers: its conversions travel with it."""
    import pickle

    system = read_ssp(in_degrees(ssp, tmp_path / "deg.ssp"))
    back = pickle.loads(pickle.dumps(system))
    assert back.conversions == system.conversions and len(back.conversions) == 2


# ---------------------------------------------------------------- refusals
def refusal(pkg):
    with pytest.raises(SystemFileError) as err:
        read_ssp(pkg)
    text = str(err.value)
    assert "\n" not in text
    return text


def test_units_of_different_dimensions_are_refused_naming_both(ssp, tmp_path):
    pkg = edited(ssp, tmp_path / "dim.ssp", {RATE[:2]: "deg/s", RATE[2:]: "m"})
    text = refusal(pkg)
    assert ("the connection PositionController.rate_command (deg/s) -> RateLoop.rate_command (m) joins "
            "connectors of different dimensions (deg/s is s-1.rad, m is m)") in text
    assert "allowed: connectors whose units have the same SI base units" in text


def test_a_unit_the_package_does_not_define_is_refused_naming_it(ssp, tmp_path):
    pkg = edited(ssp, tmp_path / "undef.ssp", {ENCODER[2:]: "arcmin"})
    text = refusal(pkg)
    assert "the connection Plant.encoder_position (rad) -> PositionController.encoder_position (arcmin)" in text
    assert "the package defines no unit 'arcmin'" in text


@pytest.mark.parametrize("kind, maps", [("BooleanMappingTransformation", "Boolean"),
                                        ("IntegerMappingTransformation", "Integer"),
                                        ("EnumerationMappingTransformation", "Enumeration")])
def test_a_mapping_transformation_on_a_real_connection_is_refused(ssp, tmp_path, kind, maps):
    pkg = edited(ssp, tmp_path / "map.ssp", connections={RATE: lambda c: ET.SubElement(c, Q("ssc", kind))})
    text = refusal(pkg)
    assert (f"the connection PositionController.rate_command (rad/s) -> RateLoop.rate_command (rad/s) has an "
            f"ssc:{kind}, which maps {maps} values; this master connects Real connectors only") in text


@pytest.mark.parametrize("edit, fragment", [
    (linear(factor=math.nan), "ssc:LinearTransformation factor = 'nan'; allowed: a finite number"),
    (lambda c: (ET.SubElement(c, Q("ssc", "LinearTransformation"), {"offset": "1 V"})),
     "ssc:LinearTransformation offset = '1 V'; allowed: a finite number"),
    (lambda c: [ET.SubElement(c, Q("ssc", "LinearTransformation")) for _ in range(2)],
     "has 2 transformations; allowed: at most one"),
    (lambda c: c.set("suppressUnitConversion", "yes"), "suppressUnitConversion = 'yes'; allowed: true or false"),
])
def test_a_transformation_that_is_not_one_is_refused(ssp, tmp_path, edit, fragment):
    assert fragment in refusal(edited(ssp, tmp_path / "lt.ssp", connections={RATE: edit}))


def test_a_unit_with_a_broken_base_unit_is_refused_naming_it(ssp, tmp_path):
    for base, fragment in (({"rad": "1.5"}, "exponent rad = '1.5'"), ({"rad": "1", "factor": "0"}, "factor '0'"),
                           ({"rad": "1", "factor": "inf"}, "factor 'inf'")):
        pkg = edited(ssp, tmp_path / "b.ssp", {ENCODER[2:]: "deg"}, units={"deg": base})
        assert f"the unit 'deg' has the {fragment}" in refusal(pkg)


# ---------------------------------------------------------------- runs
CASES = [("small-step", "gauss-seidel"), ("large-step", "gauss-seidel"), ("small-step", "jacobi")]


def case(ssp, name, algorithm):
    """(the unmodified package's run, its parameters, its stop time) of a case of CASES."""
    params = by_component(JACOBI_STABLE) if algorithm == "jacobi" else None
    stop = 6.0 if name == "large-step" else None
    return run(ssp, name, params, algorithm, stop=stop), params, stop


@pytest.mark.parametrize("name, algorithm", CASES)
def test_a_controller_in_64ths_of_a_radian_runs_to_the_bit_as_the_package_in_rad(ssp, tmp_path, name, algorithm):
    """Both masters (and Jacobi's initial pass) convert the two connections: every recorded value
    is the unmodified package's, to the bit; without the conversions the same controller drives
    the antenna 64 times too far."""
    want, params, stop = case(ssp, name, algorithm)
    got = run(in_degrees(ssp, tmp_path / "rad64.ssp", "rad64"), name, params, algorithm, "rad64", stop)
    assert got.columns == want.columns
    for col in want.columns:
        scale = 64.0 if col.startswith("PositionController.") else 1.0
        assert np.array_equal(got[col] / scale, want[col]), col
    assert ("Plant.encoder_position -> PositionController.encoder_position (rad to rad64: value * 64.0 + 0.0)"
            in got.settings["connections"])
    # the same controller in 64ths of a radian, without the conversions
    wrong = run(ssp, name, params, algorithm, "rad64", stop)
    assert worst(wrong, want, "rad64")[0] > 0.5
    y, y0 = wrong["Plant.antenna_position"], want["Plant.antenna_position"]
    assert y[-1] / y0[-1] == pytest.approx(64.0, rel=0.3)


LOOP = ("Plant.encoder_position", "Plant.antenna_position", "Plant.antenna_rate", "Plant.motor_rate",
        "Plant.motor_position_1", "Plant.motor_position_2", "PositionController.rate_command",
        "PositionController.preprocessed_command", "PositionController.feedforward_rate",
        "Backlash.torque_command_1", "Backlash.torque_command_2")
"""The loop's angles, rates and torque commands, which the rounding of a conversion moves by no more
than it: the others are differences of nearly equal values (the rate error the rate loop amplifies,
the servo error) or the stiff gear mesh's response to them (acceleration, mesh torques)."""


@pytest.mark.parametrize("name, algorithm", CASES)
def test_a_controller_in_degrees_runs_as_the_package_in_rad(ssp, tmp_path, name, algorithm):
    """180/pi and pi/180 round (to 1e-16): the loop's angles, rates and torque commands are the
    unmodified package's to 1e-12 of their largest value; the other columns, differences of nearly
    equal values, to 1e-7. Without the conversions: 57 times too far."""
    want, params, stop = case(ssp, name, algorithm)
    got = run(in_degrees(ssp, tmp_path / "deg.ssp"), name, params, algorithm, "deg", stop)
    diff = differences(got, want, "deg")
    assert max(diff[c] for c in LOOP) <= 1e-12, {c: f"{diff[c]:.2g}" for c in LOOP}
    assert max(diff.values()) <= 1e-7, {c: f"{d:.2g}" for c, d in diff.items()}
    # the run's settings say which connections convert, and how
    assert ("Plant.encoder_position -> PositionController.encoder_position (rad to deg: value * "
            f"{1 / DEG!r} + 0.0)") in got.settings["connections"]
    assert ("PositionController.rate_command -> RateLoop.rate_command (deg/s to rad/s: value * "
            f"{DEG!r} + 0.0)") in got.settings["connections"]
    assert sum("(" in c for c in got.settings["connections"]) == 2
    assert not any("(" in c for c in want.settings["connections"])
    # the same controller in degrees without the conversions
    wrong = run(ssp, name, params, algorithm, "deg", stop)
    assert worst(wrong, want, "deg")[0] > 0.5
    y, y0 = wrong["Plant.antenna_position"], want["Plant.antenna_position"]
    assert y[-1] / y0[-1] == pytest.approx(1 / DEG, rel=0.3)       # about 57.3 times as far


def test_linear_transformations_convert_as_the_units_do(ssp, tmp_path):
    """The same two conversions as explicit ssc:LinearTransformations between connectors in rad,
    or between the connectors in 64ths of a radian with the unit conversion suppressed: the same
    run, to the bit."""
    want = run(ssp, "small-step")
    explicit = edited(ssp, tmp_path / "lt.ssp", connections={ENCODER: linear(64.0), RATE: linear(1 / 64)})
    assert worst(run(explicit, "small-step", unit="rad64"), want, "rad64")[0] == 0.0
    suppressed = in_degrees(ssp, tmp_path / "sup.ssp", "rad64", connections={
        ENCODER: linear(64.0, suppress="true"), RATE: linear(1 / 64, suppress="true")})
    assert worst(run(suppressed, "small-step", unit="rad64"), want, "rad64")[0] == 0.0
    # a transformation that is not the inverse of the controller's scale: visibly another run
    off = edited(ssp, tmp_path / "off.ssp", connections={RATE: linear(2.0)})
    assert worst(run(off, "small-step"), want)[0] > 0.01


# ---------------------------------------------------------------- the plan
def test_the_schedule_writes_a_converted_connection_with_its_factor_and_offset():
    conversions = {("A", "y", "B", "u"): Conversion(3.0, 0.5, "x")}
    order = [("A", "y", "B", "u", 1, 2), ("A", "z", "B", "w", 3, 4)]
    for algorithm in ("gauss-seidel", "jacobi"):
        steps = plan.schedule(["A", "B"], order, {"A": ([1, 3], 0), "B": ([], 2)}, {("A", 1): 0, ("A", 3): 1},
                              [], {"A": {"y": [], "z": []}, "B": {}}, {"A": {}, "B": {"u": 2, "w": 4}}, algorithm,
                              conversions)
        writes = [e for e in steps if e[0] == "write"]
        assert writes == [("write", "B", [(2, ("row", 0, 3.0, 0.5)), (4, ("row", 1))])]


def test_the_compiled_exchange_converts_only_what_converts():
    """A plain copy stays ``b[j] = row[src]``; a converted one is ``row[src] * k + o`` with its
    constants bound."""
    row = (ctypes.c_double * 2)(2.0, 5.0)
    buf = (ctypes.c_double * 2)()
    seen = []
    op = (lambda *args: seen.append(tuple(args[0])) or 0, (buf,), ((buf, 0, 0), (buf, 1, 1, 3.0, 0.5)), ("B", "set"))
    exchange, _ = calls.compile_plan({"row": row, "time": ctypes.c_double(), "drives": [], "ops": [op],
                                      "steppers": []}, lambda who: "")
    exchange(0)
    assert seen == [(2.0, 15.5)]
    names = exchange.__code__.co_varnames
    assert "k0_1" in names and "o0_1" in names and "k0_0" not in names and "o0_0" not in names
