"""Arbitrary input to the readers people feed by hand: a clean refusal (the project's own error, one
message naming the input) or a correct result, never another exception.

Property-based (Hypothesis): command files as text and as bytes, --set values, SSV parameter
values (the reader of a package's parameter sets) from arbitrary strings; system packages
(``system.read_ssp``) whose SystemStructure.ssd or parameter sets are any text or bytes, or the
package's own XML edited (attributes set to any string or removed, elements dropped, duplicated
or added, connectors in any units, any transformations), where a result must be a system the
master can run; and sweep specifications (``sweeps.spec``: ``load_spec``, ``build``,
``spec_from_args``) from any text, any TOML values in a valid spec and any options. What the
properties found is kept below as plain cases, the defects of sweeps/spec.py that are not fixed
yet as expected failures.
"""

import contextlib
import copy
import datetime
import io
import json
import math
import string
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from antenna_testbed.components.cores import parameters
from antenna_testbed.components.cores.parameters import ParameterError
from antenna_testbed.orchestrator.engine import command_file
from antenna_testbed.orchestrator.engine import errors
from antenna_testbed.orchestrator.engine import system as ssp_system
from antenna_testbed.orchestrator.engine.options import parse_sets
from antenna_testbed.orchestrator.frontends.sweeps import spec as sweep_spec

FUZZ = settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])

ROWS = st.lists(st.tuples(st.floats(allow_nan=True, allow_infinity=True), st.floats(allow_nan=True,
                                                                                    allow_infinity=True)),
                max_size=20)
CELLS = st.text(alphabet=string.digits + string.ascii_letters + " .,;\t-+eE_%()[]\"'\n\r", max_size=300)


@FUZZ
@given(text=CELLS)
def test_any_text_as_a_command_file_is_read_or_refused(tmp_path, text):
    path = tmp_path / "fuzz.csv"
    path.write_text(text, encoding="utf-8")
    try:
        times, values = command_file.read(path)
    except command_file.CommandFileError as err:
        assert str(path) in str(err) and "\n" not in str(err).strip()
        return
    assert len(times) == len(values) >= 1
    assert all(math.isfinite(t) for t in times) and all(math.isfinite(v) for v in values)
    assert all(b >= a for a, b in zip(times, times[1:])) and times[0] >= 0


@FUZZ
@given(data=st.binary(max_size=400))
def test_any_bytes_as_a_command_file_are_read_or_refused(tmp_path, data):
    path = tmp_path / "fuzz.bin"
    path.write_bytes(data)
    try:
        command_file.read(path)
    except command_file.CommandFileError as err:
        assert str(path) in str(err)


@FUZZ
@given(rows=ROWS)
def test_numeric_rows_are_read_as_written_or_refused(tmp_path, rows):
    path = tmp_path / "rows.csv"
    path.write_text("time,value\n" + "".join(f"{t!r},{v!r}\n" for t, v in rows))
    try:
        times, values = command_file.read(path)
    except command_file.CommandFileError:
        return
    assert list(times) == [t for t, _ in rows]


@FUZZ
@given(key=st.sampled_from(["RateLoop.k_rate", "PositionController.v_max", "Backlash.mode",
                            "PositionController.anti_windup", "Plant.encoder_resolution", "X.y", "RateLoop"]),
       raw=st.text(max_size=40))
def test_any_set_value_is_taken_or_refused_naming_it(key, raw):
    item = f"{key}={raw}"
    try:
        out = parse_sets([item])
    except (errors.TestbedError, ParameterError) as err:
        assert "\n" not in str(err)
        return
    comp, name = key.split(".")
    value = out[comp][name]
    assert not isinstance(value, float) or math.isfinite(value)


@FUZZ
@given(raw=st.text(max_size=40), tag=st.sampled_from(["Real", "Integer", "Boolean"]))
def test_any_ssv_value_is_read_or_refused_naming_it(raw, tag):
    from antenna_testbed.orchestrator.engine.errors import SystemFileError
    from antenna_testbed.orchestrator.engine.system import NS, _value

    el = ET.Element(f"{{{NS['ssv']}}}Parameter", {"name": "k_rate"})
    ET.SubElement(el, f"{{{NS['ssv']}}}{tag}", {"value": raw})
    try:
        value = _value(el, "fuzz.ssv")
    except SystemFileError as err:
        assert "fuzz.ssv" in str(err)
        return
    assert isinstance(value, (bool, int, float))
    assert not isinstance(value, float) or math.isfinite(value)


# ---------------------------------------------------------------- system packages (system.read_ssp)
SSP_FUZZ = settings(max_examples=250, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                           HealthCheck.too_slow])
_SKELETONS = {}


def skeleton(ssp):
    """The members of the package ``ssp`` with each FMU emptied: read_ssp only looks them up."""
    if ssp not in _SKELETONS:
        with zipfile.ZipFile(ssp) as z:
            _SKELETONS[ssp] = {n: (b"" if n.endswith(".fmu") else z.read(n)) for n in z.namelist()}
    return dict(_SKELETONS[ssp])


def package(folder, members):
    path = Path(folder) / "fuzz.ssp"
    with zipfile.ZipFile(path, "w") as z:
        for name, data in members.items():
            z.writestr(name, data)
    return path


def assert_refusal(err, path):
    """The project's one-line refusal, naming the package."""
    assert isinstance(err, (errors.TestbedError, ParameterError)), repr(err)
    assert "\n" not in str(err).strip() and str(path) in str(err), str(err)


def assert_valid_system(s, members):
    """What the master relies on in a System read from a package."""
    assert s.components and all(isinstance(n, str) and n for n in s.components)
    for name, source in s.components.items():
        assert isinstance(source, str) and ssp_system._inside(source) and source in members
    fed = set()
    for c in s.connections:
        assert len(c) == 4 and all(isinstance(x, str) and x for x in c), c
        assert c[0] in s.components and c[2] in s.components, c
        assert (c[2], c[3]) not in fed
        fed.add((c[2], c[3]))
        conv = s.conversions.get(tuple(c))
        assert conv is None or math.isfinite(conv.factor) and math.isfinite(conv.offset)
    for name, unit, element, connector in s.inputs:
        assert all(isinstance(x, str) and x for x in (name, element, connector)) and isinstance(unit, str)
        assert element in s.components and (element, connector) not in fed
    assert math.isfinite(s.step_size) and s.step_size > 0
    assert math.isfinite(s.start_time) and math.isfinite(s.stop_time)
    for comp, values in s.parameters.items():
        assert comp in s.components
        for pname, value in values.items():
            assert isinstance(value, (bool, int, float)) and (not isinstance(value, float) or math.isfinite(value))
            if comp in parameters.PARAMETERS:
                assert parameters.check(comp, pname, value) == value
    for comp, values in s.start_values.items():
        assert comp in s.components
        assert all(isinstance(v, (bool, int, float)) for v in values.values())
    assert all(isinstance(k, str) and isinstance(v, str) for k, v in s.guids.items())
    assert isinstance(s.description, str) and isinstance(s.parameter_set, str)


def read_or_refuse(folder, members):
    path = package(folder, members)
    try:
        s = ssp_system.read_ssp(path)
    except (errors.TestbedError, ParameterError) as err:
        assert_refusal(err, path)
        return None
    assert_valid_system(s, members)
    return s


XML_TEXT = st.text(alphabet=st.characters(blacklist_categories=("Cs",)), max_size=30)
"""Text an XML attribute can carry (control characters included, which no XML parser takes)."""
VALUES = st.one_of(XML_TEXT, st.sampled_from(["", " ", "0", "1", "-1", "0.0", "-0", "1e400", "-1e400", "nan", "inf",
                                              "1_0", "0x10", "true", "false", "yes", "rad", "deg", "deg/s", "m", "1",
                                              "resources/Plant.fmu", "../x.fmu", "/abs", "C:x", "Plant", "RateLoop",
                                              "PositionController", "Backlash", "position_command", "default",
                                              "2147483648", "99999999999999999999999", "1" * 400]),
                   st.integers().map(str), st.integers(-10 ** 400, 10 ** 400).map(str), st.floats().map(repr))
ATTRIBUTES = ("name", "source", "unit", "kind", "type", "startElement", "startConnector", "endElement",
              "endConnector", "suppressUnitConversion", "factor", "offset", "rad", "s", "m", "kg", "stepSize",
              "baseStepSize", "startTime", "stopTime", "value", "element", "connector", "component", "guid",
              "description", "version")
PALETTE = (("ssc", "LinearTransformation"), ("ssc", "BooleanMappingTransformation"),
           ("ssc", "IntegerMappingTransformation"), ("ssc", "EnumerationMappingTransformation"), ("ssc", "Unit"),
           ("ssc", "BaseUnit"), ("ssc", "Real"), ("ssc", "Integer"), ("ssc", "Boolean"), ("ssd", "Connection"),
           ("ssd", "Connector"), ("ssd", "Component"), ("ssd", "Units"), ("ssd", "ParameterBinding"),
           ("ssd", "ParameterValues"), ("ssv", "ParameterSet"), ("ssv", "Parameters"), ("ssv", "Parameter"),
           ("ssv", "Real"), ("ssv", "Integer"), ("ssv", "Boolean"), ("osp", "FixedStepAlgorithm"),
           ("tb", "Input"), ("tb", "FMU"))
EDITS = st.lists(st.tuples(st.sampled_from(["attribute", "unset", "drop", "duplicate", "insert"]),
                           st.integers(0, 10 ** 6), st.integers(0, 10 ** 6), VALUES), min_size=1, max_size=6)
"""Edits of an XML tree: an attribute (the element's own or a name SSP uses) set to any value or
removed, an element dropped, duplicated, or given a child element of SSP's."""


def edit_xml(data, edits):
    root = ET.fromstring(data)
    for op, i, j, value in edits:
        parents = {child: parent for parent in root.iter() for child in parent}
        elements = list(root.iter())
        tags = sorted({e.tag for e in elements})            # each kind of element as likely as another
        same = [e for e in elements if e.tag == tags[i % len(tags)]]
        el = same[(i // len(tags)) % len(same)]
        if op == "attribute":
            names = sorted(el.attrib) + list(ATTRIBUTES)
            el.set(names[j % len(names)], value)
        elif op == "unset":
            if el.attrib:
                del el.attrib[sorted(el.attrib)[j % len(el.attrib)]]
        elif op == "insert":
            prefix, tag = PALETTE[j % len(PALETTE)]
            ET.SubElement(el, f"{{{ssp_system.NS[prefix]}}}{tag}", {ATTRIBUTES[j % len(ATTRIBUTES)]: value})
        elif el is not root:
            parent = parents[el]
            if op == "drop":
                parent.remove(el)
            else:
                parent.insert(list(parent).index(el), copy.deepcopy(el))
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


SSVS = ("Plant", "RateLoop", "PositionController", "Backlash")


@SSP_FUZZ
@given(data=st.one_of(st.text(max_size=400).map(lambda t: t.encode("utf-8", "surrogatepass")), st.binary(max_size=400)))
def test_any_text_or_bytes_as_the_system_structure_is_read_or_refused(ssp, tmp_path, data):
    read_or_refuse(tmp_path, {**skeleton(ssp), "SystemStructure.ssd": data})


@SSP_FUZZ
@given(component=st.sampled_from(SSVS),
       data=st.one_of(st.text(max_size=400).map(lambda t: t.encode("utf-8", "surrogatepass")), st.binary(max_size=400)))
def test_any_text_or_bytes_as_a_parameter_set_are_read_or_refused(ssp, tmp_path, component, data):
    read_or_refuse(tmp_path, {**skeleton(ssp), f"resources/{component}.ssv": data})


@SSP_FUZZ
@given(edits=EDITS)
def test_an_edited_system_structure_is_read_or_refused(ssp, tmp_path, edits):
    members = skeleton(ssp)
    members["SystemStructure.ssd"] = edit_xml(members["SystemStructure.ssd"], edits)
    read_or_refuse(tmp_path, members)


@SSP_FUZZ
@given(component=st.sampled_from(SSVS), edits=EDITS)
def test_an_edited_parameter_set_is_read_or_refused(ssp, tmp_path, component, edits):
    members = skeleton(ssp)
    members[f"resources/{component}.ssv"] = edit_xml(members[f"resources/{component}.ssv"], edits)
    read_or_refuse(tmp_path, members)


UNIT_NAMES = st.sampled_from(["rad", "deg", "rad/s", "deg/s", "m", "N.m", "furlong", "", "1", "%"])
BASE_UNIT = st.dictionaries(st.sampled_from(["kg", "m", "s", "A", "K", "mol", "cd", "rad", "factor", "offset"]),
                            VALUES, max_size=4)


@SSP_FUZZ
@given(ends=st.lists(st.tuples(st.integers(0, 5), st.booleans(), st.one_of(UNIT_NAMES, XML_TEXT)), max_size=6),
       units=st.dictionaries(UNIT_NAMES, BASE_UNIT, max_size=4),
       transforms=st.lists(st.tuples(st.integers(0, 5), st.sampled_from(["LinearTransformation",
                                                                            "BooleanMappingTransformation",
                                                                            "FooTransformation"]),
                                     st.dictionaries(st.sampled_from(["factor", "offset"]), VALUES, max_size=2),
                                     st.one_of(st.none(), VALUES)), max_size=3))
def test_connector_units_and_transformations_are_converted_or_refused(ssp, tmp_path, ends, units, transforms):
    """The six connections with their connectors in other units (any name, defined or not), units
    defined with any ssc:BaseUnit, and transformations (any kind, any factor and offset): a
    conversion with a finite factor and offset, or a one-line refusal naming the connection."""
    members = skeleton(ssp)
    root = ET.fromstring(members["SystemStructure.ssd"])
    q = lambda prefix, tag: f"{{{ssp_system.NS[prefix]}}}{tag}"
    conns = list(root.iter(q("ssd", "Connection")))
    connectors = {(comp.get("name"), c.get("name")): c for comp in root.iter(q("ssd", "Component"))
                  for c in comp.iter(q("ssd", "Connector"))}
    for k, end, unit in ends:
        c = conns[k % len(conns)]
        key = (c.get("endElement"), c.get("endConnector")) if end else (c.get("startElement"), c.get("startConnector"))
        connectors[key].find("ssc:Real", ssp_system.NS).set("unit", unit)
    table = root.find("ssd:Units", ssp_system.NS)
    for name, base in units.items():
        ET.SubElement(ET.SubElement(table, q("ssc", "Unit"), {"name": name}), q("ssc", "BaseUnit"), base)
    for k, kind, attrib, suppress in transforms:
        c = conns[k % len(conns)]
        ET.SubElement(c, q("ssc", kind), attrib)
        if suppress is not None:
            c.set("suppressUnitConversion", suppress)
    members["SystemStructure.ssd"] = ET.tostring(root, encoding="UTF-8")
    s = read_or_refuse(tmp_path, members)
    if s is not None and not transforms:
        for a, ac, b, bc in s.connections:
            ua = connectors[(a, ac)].find("ssc:Real", ssp_system.NS).get("unit")
            ub = connectors[(b, bc)].find("ssc:Real", ssp_system.NS).get("unit")
            if not ua or not ub or ua == ub:
                assert (a, ac, b, bc) not in s.conversions


@SSP_FUZZ
@given(component=st.sampled_from(SSVS), k=st.integers(0, 100),
       tag=st.sampled_from(["its own", "its own", "its own", "Real", "Integer", "Boolean", "String", None]),
       value=st.one_of(st.none(), VALUES), unit=st.one_of(st.none(), UNIT_NAMES, st.sampled_from(
           ["rad.s", "deg.s", "deg/s2", "rad/s2", "N.m/rad", "Ohm", "rpm"]), XML_TEXT))
def test_any_value_of_a_parameter_is_taken_or_refused(ssp, tmp_path, component, k, tag, value, unit):
    """One parameter of a set given any type element, value and unit."""
    members = skeleton(ssp)
    name = f"resources/{component}.ssv"
    root = ET.fromstring(members[name])
    ns = ssp_system.NS
    p = root.findall("ssv:Parameters/ssv:Parameter", ns)[k % len(root.findall("ssv:Parameters/ssv:Parameter", ns))]
    if tag == "its own":
        tag = p[0].tag.rpartition("}")[2]
    for child in list(p):
        p.remove(child)
    if tag is not None:
        attrib = {key: v for key, v in (("value", value), ("unit", unit)) if v is not None}
        ET.SubElement(p, f"{{{ns['ssv']}}}{tag}", attrib)
    members[name] = ET.tostring(root, encoding="UTF-8")
    s = read_or_refuse(tmp_path, members)
    if s is not None:
        table = parameters.table(component)
        taken = s.parameters[component].get(p.get("name"))
        assert taken is not None and isinstance(taken, {"Real": float, "Integer": int, "Boolean": bool}[
            table[p.get("name")].kind])


# ---------------------------------------------------------------- sweep specifications (sweeps.spec)
SPEC_FUZZ = settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                            HealthCheck.too_slow])


def toml_string(text):
    """``text`` as a TOML basic string."""
    out = []
    for ch in text:
        if ch in '"\\':
            out.append("\\" + ch)
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def toml_value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v == math.inf else ("-inf" if v == -math.inf else repr(v)))
    if isinstance(v, str):
        return toml_string(v)
    if isinstance(v, (datetime.date, datetime.time)):
        return v.isoformat()
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    return "{" + ", ".join(f"{toml_string(k)} = {toml_value(x)}" for k, x in v.items()) + "}"


def toml_document(spec):
    return "".join(f"{toml_string(k)} = {toml_value(v)}\n" for k, v in spec.items())


KEYS = st.one_of(st.sampled_from(["RateLoop.k_rate", "RateLoop.k_rp", "PositionController.v_max", "Backlash.mode",
                                  "PositionController.anti_windup", "Plant.substeps", "Plant.encoder_resolution",
                                  "Wind.seed", "LQGDesign.design_wind_speed", "X.y", "RateLoop", "",
                                  " RateLoop.k_rate ", "RateLoop.k_rate.x"]), st.text(max_size=12))
"""Keys of parameters, as people write them and as they might."""
TEXT = st.text(alphabet=st.characters(blacklist_categories=("Cs",)), max_size=20)
LEAVES = st.one_of(st.booleans(), st.integers(), st.integers(-10 ** 400, 10 ** 400), st.floats(),
                   st.sampled_from([0, 1, 2, -1, 0.5, 1e-300, 1e300, 100_000, 100_001, 86_400, 86_401, 0.005]),
                   TEXT, st.sampled_from(["small-step", "large-step", "command", "frequency-response",
                                          "wind-gusts", "jacobi", "gauss-seidel", "position", "rate", "1.5", "true",
                                          "../x.csv", "\x00", "nowhere.csv", ".", "/"]),
                   st.dates(), st.datetimes(), st.times())
TOML_VALUES = st.recursive(LEAVES, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                           st.dictionaries(st.one_of(KEYS, st.sampled_from(
                                                               ["start", "stop", "num", "min", "max", "log",
                                                                "values", "samples", "seed", "parameters"])),
                                                               inner, max_size=4)), max_leaves=8)
"""Any value a TOML file can hold."""
PATHS = st.sampled_from([("scenario",), ("stop_time",), ("master",), ("name",), ("command_file",), ("set",),
                         ("grid",), ("random",), ("frequency_response",), ("extra",),
                         ("set", "*"), ("grid", "*"), ("grid", "RateLoop.k_rate"), ("grid", "RateLoop.k_rate", "start"),
                         ("grid", "RateLoop.k_rate", "stop"), ("grid", "RateLoop.k_rate", "num"),
                         ("random", "samples"), ("random", "seed"), ("random", "parameters"),
                         ("random", "parameters", "*"), ("random", "parameters", "RateLoop.k_rate", "min"),
                         ("random", "parameters", "RateLoop.k_rate", "max"),
                         ("random", "parameters", "RateLoop.k_rate", "log"),
                         ("random", "parameters", "RateLoop.k_rate", "values"), ("frequency_response", "loop"),
                         ("frequency_response", "frequencies_hz"), ("frequency_response", "amplitude"),
                         ("frequency_response", "discard"), ("frequency_response", "periods")])
SPEC_EDITS = st.lists(st.tuples(PATHS, KEYS, st.one_of(st.just(None), TOML_VALUES)), min_size=1, max_size=5)
"""Edits of a valid spec: the value at a key (``*``: a parameter key) set to any TOML value, or removed (None)."""

BASES = [
    {"scenario": "small-step", "stop_time": 0.5, "grid": {"RateLoop.k_rate": [1.0, 1.2]}},
    {"scenario": "small-step", "stop_time": 0.5, "set": {"Backlash.mode": 2},
     "grid": {"RateLoop.k_rate": {"start": 1.0, "stop": 1.2, "num": 3}}},
    {"scenario": "large-step", "stop_time": 1.0, "master": "jacobi",
     "random": {"samples": 3, "seed": 1, "parameters": {"RateLoop.k_rate": {"min": 0.5, "max": 1.5, "log": True},
                                                        "PositionController.anti_windup": {"values": [True, False]}}}},
    {"scenario": "frequency-response", "frequency_response": {"loop": "rate", "frequencies_hz": [1, 10]},
     "grid": {"PositionController.v_max": [1.4, 2.8]}},
]


def edit_spec(base, edits):
    spec = copy.deepcopy(base)
    for path, key, value in edits:
        path = tuple(key if p == "*" else p for p in path)
        table = spec
        for p in path[:-1]:
            if not isinstance(table.get(p), dict):
                table[p] = {}
            table = table[p]
        if value is None:
            table.pop(path[-1], None)
        else:
            table[path[-1]] = value
    return spec


def assert_valid_build(built):
    plan, runs, fixed = built
    assert plan["kind"] in ("time", "frequency") and plan["master"] in sweep_spec.MASTERS
    if plan["kind"] == "time":
        assert sweep_spec.H <= plan["stop"] <= sweep_spec.MAX_STOP_TIME
        assert np.all(np.isfinite(plan["samples"]))
    else:
        assert plan["freqs"] and all(0 < f < 100 for f in plan["freqs"]) and math.isfinite(plan["amplitude"])
    assert 1 <= len(runs) <= sweep_spec.MAX_RUNS
    for values in (sweep_spec.to_si(runs[0]), sweep_spec.to_si(runs[-1]), fixed):
        for comp, named in values.items():
            for name, value in named.items():
                parameters.check(comp, name, value)
    json.dumps(runs, default=float)


def refuses_cleanly(call, *args, naming=""):
    """``call(*args)``, or None for the project's one-line refusal (naming ``naming``); any other
    exception fails the test."""
    try:
        return call(*args)
    except (errors.TestbedError, ParameterError) as err:
        assert "\n" not in str(err).strip() and naming in str(err), str(err)
        return None


def build_or_refuse(spec, where="sweep spec fuzz.toml"):
    built = refuses_cleanly(sweep_spec.build, spec, where)
    if built is not None:
        assert_valid_build(built)
    return built


def load_or_refuse(path):
    spec = refuses_cleanly(sweep_spec.load_spec, path, naming=str(path))
    if spec is None:
        return None
    assert isinstance(spec, dict)
    return build_or_refuse(spec, f"sweep spec {path}")


TOMLISH = st.text(alphabet=string.ascii_letters + string.digits + " =[]{}.,\"'#\n\t-+_:", max_size=200)


NESTED = st.one_of(st.integers(1, 3000).map(lambda n: f"stop_time = {'[' * n}{']' * n}\n"),
                   st.integers(1, 3000).map(lambda n: f"stop_time = {'{a = ' * n}1{'}' * n}\n"))
"""Arrays and inline tables nested up to 3000 deep."""
SPEC_TEXTS = st.one_of(TOMLISH, st.text(max_size=200), st.dictionaries(st.one_of(st.sampled_from(
    sweep_spec.SPEC_KEYS), TEXT), TOML_VALUES, max_size=6).map(toml_document), NESTED)
"""TOML-like text, any text, TOML documents of any keys and values, and values nested deep."""


@SPEC_FUZZ
@given(text=SPEC_TEXTS)
def test_any_text_as_a_sweep_spec_is_read_or_refused(tmp_path, text):
    path = tmp_path / "fuzz.toml"
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    load_or_refuse(path)


@SPEC_FUZZ
@given(data=st.binary(max_size=200))
def test_any_bytes_as_a_sweep_spec_are_read_or_refused(tmp_path, data):
    path = tmp_path / "fuzz.toml"
    path.write_bytes(data)
    load_or_refuse(path)


@SPEC_FUZZ
@given(base=st.sampled_from(BASES), edits=SPEC_EDITS)
def test_any_value_in_a_valid_sweep_spec_is_taken_or_refused(tmp_path, base, edits):
    """The spec as Python values (api.sweep takes a dict) and as the TOML file that holds them."""
    spec = edit_spec(base, edits)
    build_or_refuse(copy.deepcopy(spec))
    path = tmp_path / "fuzz.toml"
    path.write_text(toml_document(spec), encoding="utf-8")
    load_or_refuse(path)


BIG = st.one_of(st.integers(), st.integers(-10 ** 400, 10 ** 400))
NUMBER_TEXT = st.one_of(BIG.map(str), st.floats().map(repr), st.sampled_from(["1", "2", "0.5", "-1", "0", "1e400"]))
OPTION_TEXT = st.one_of(TEXT, st.builds(lambda k, v: f"{k}={v}", KEYS, st.one_of(
    TEXT, st.lists(NUMBER_TEXT, max_size=3).map(",".join), st.lists(NUMBER_TEXT, min_size=2, max_size=3).map(":".join),
    st.builds(lambda a, b: f"{a}:{b}:log", NUMBER_TEXT, NUMBER_TEXT),
    st.sampled_from(["1,2", "1:2:3", "1,,2", ",", "true,false", "1:2:lin"]))))
"""--set, --grid and --random values as people type them, and as they might."""
OPTIONS = st.lists(st.one_of(
    st.tuples(st.sampled_from(["--set", "--grid", "--random", "--frequencies", "--scenario", "--name",
                               "--command-file"]), OPTION_TEXT),
    st.tuples(st.sampled_from(["--stop-time", "--amplitude"]), st.floats().map(repr)),
    st.tuples(st.sampled_from(["--samples", "--seed"]), BIG.map(str)),
    st.tuples(st.just("--loop"), st.sampled_from(["position", "rate"])),
    st.tuples(st.just("--master"), st.sampled_from(sweep_spec.MASTERS))), max_size=6)
COMMANDS = st.sampled_from([["--scenario", "small-step", "--stop-time", "0.5"],
                            ["--scenario", "small-step", "--stop-time", "0.5", "--random", "RateLoop.k_rate=1:2"],
                            ["--scenario", "small-step", "--stop-time", "0.5", "--grid", "RateLoop.k_rate=1,2"],
                            ["--scenario", "frequency-response", "--grid", "RateLoop.k_rate=1,2"]])


@SPEC_FUZZ
@given(command=COMMANDS, options=OPTIONS)
def test_any_sweep_options_are_taken_or_refused(command, options):
    from antenna_testbed.orchestrator.frontends.cli import build_parser

    argv = ["sweep", *command, *(f"{option}={text}" for option, text in options)]
    try:
        with contextlib.redirect_stderr(io.StringIO()):
            args = build_parser().parse_args(argv)
    except SystemExit:                 # argparse's own refusal of a value of the wrong type
        return
    got = refuses_cleanly(sweep_spec.spec_from_args, args)
    if got is not None:
        build_or_refuse(*got)


# ---------------------------------------------------------------- what the properties found
def ssd_edited(ssp, old, new):
    members = skeleton(ssp)
    assert members["SystemStructure.ssd"].count(old) >= 1, old
    members["SystemStructure.ssd"] = members["SystemStructure.ssd"].replace(old, new)
    return members


def refused(folder, members, fragment):
    path = package(folder, members)
    with pytest.raises(errors.SystemFileError) as err:
        ssp_system.read_ssp(path)
    assert_refusal(err.value, path)
    assert fragment in str(err.value), str(err.value)


def test_found_an_integer_of_400_digits_in_a_parameter_set(ssp, tmp_path):
    """int('1' * 400) is a Python int; the parameter table's float() of it raised OverflowError."""
    members = skeleton(ssp)
    members["resources/Backlash.ssv"] = members["resources/Backlash.ssv"].replace(
        b'<ssv:Integer value="1"', b'<ssv:Integer value="' + b"1" * 400 + b'"')
    refused(tmp_path, members, "parameter 'mode' = '" + "1" * 400 + "' is not allowed; allowed: an ssv:Integer "
                               "from -2147483648 to 2147483647")


def test_found_a_system_structure_without_elements(ssp, tmp_path):
    """A System without ssd:Elements was a system of no components, whose input drove nothing."""
    members = skeleton(ssp)
    root = ET.fromstring(members["SystemStructure.ssd"])
    system = root.find("ssd:System", ssp_system.NS)
    system.remove(system.find("ssd:Elements", ssp_system.NS))
    system.remove(system.find("ssd:Connections", ssp_system.NS))
    members["SystemStructure.ssd"] = ET.tostring(root)
    refused(tmp_path, members, "the system has no components")


@pytest.mark.parametrize("old, new, fragment", [
    (b'<ssd:Component name="Backlash"', b'<ssd:Component', "a component (source 'resources/Backlash.fmu') has no name"),
    (b'endElement="Plant" endConnector="torque_command_2"', b'endElement="Plant"',
     "a connection Backlash.torque_command_2 -> Plant.None names no connector of Plant"),
    (b'element="PositionController" connector="position_command"', b'connector="position_command"',
     "the system input 'position_command' (into None.position_command) names no input of a component"),
    (b'element="PositionController" connector="position_command"', b'element="Position&#10;Controller" '
     b'connector="position_command"', "(into 'Position\\nController'.position_command) names no input"),
    (b'element="PositionController" connector="position_command"',
     b'element="PositionController" connector="encoder_position"',
     "the input PositionController.encoder_position is fed by Plant.encoder_position too"),
    (b'<tb:FMU component="Plant" ', b'<tb:FMU ', "an FMU of the antenna-testbed-fmi.fmus annotation names no "
                                              "component"),
], ids=["component-without-name", "connection-without-end-connector", "input-without-element",
        "newline-in-an-element", "input-a-connection-feeds", "fmu-without-component"])
def test_found_a_system_structure_that_names_nothing(ssp, tmp_path, old, new, fragment):
    """What the reader took before: a system input without its element (the master then failed with a
    bare KeyError), a connection without its end connector or a component without a name (taken as
    None: refused later in words about None), a tb:FMU without its component, and a newline in a name,
    which split the refusal in two lines. A system input into an input that a connection feeds ran, its
    values overwritten by the connection's at every step; that one is not a Hypothesis find but the
    property's (assert_valid_system), added with the others."""
    refused(tmp_path, ssd_edited(ssp, old, new), fragment)


SPEC_DEFECTS = [
    ("a grid value of 309 digits", {"grid": {"RateLoop.k_rate": [10 ** 309]}}),
    ("a stop time of 309 digits", {"stop_time": 10 ** 309}),
    ("a number of samples of 309 digits", {"random": {"samples": 10 ** 309, "parameters": {
        "RateLoop.k_rate": {"min": 1, "max": 2}}}}),
    ("a frequency of 309 digits", {"scenario": "frequency-response", "frequency_response": {
        "frequencies_hz": [10 ** 309]}}),
]


@pytest.mark.parametrize("what, change", SPEC_DEFECTS, ids=[w for w, _ in SPEC_DEFECTS])
def test_a_sweep_spec_integer_past_floats_range_is_refused(what, change):
    spec = {"scenario": "small-step", "stop_time": 0.5, "grid": {"RateLoop.k_rate": [1.0, 1.2]}, **change}
    if "random" in change:
        spec.pop("grid")
    with pytest.raises(errors.InputFileError, match="sweep spec x.toml: "):
        sweep_spec.build(spec, "sweep spec x.toml")


@pytest.mark.parametrize("option", ["--samples=" + "1" * 400, "--grid=RateLoop.k_rp=1:2:" + "1" * 400])
def test_a_sweep_option_past_floats_range_is_refused(option):
    from antenna_testbed.orchestrator.frontends.cli import build_parser

    args = build_parser().parse_args(["sweep", "--scenario", "small-step", "--random", "RateLoop.k_rate=1:2",
                                      "--samples=2", option])
    with pytest.raises(errors.TestbedError, match=r"= \(an integer of 400 digits\) is not allowed; allowed: 1 to "):
        sweep_spec.build(*sweep_spec.spec_from_args(args))


def test_a_seed_of_400_digits_is_a_seed():
    """NumPy's generator takes a seed of any size: the same seed draws the same values."""
    from antenna_testbed.orchestrator.frontends.cli import build_parser

    def drawn(seed):
        args = build_parser().parse_args(["sweep", "--scenario", "small-step", "--random", "RateLoop.k_rate=1:2",
                                          "--samples=3", f"--seed={seed}"])
        return sweep_spec.build(*sweep_spec.spec_from_args(args))[1]
    assert drawn("1" * 400) == drawn("1" * 400) != drawn("1" * 399)


def test_a_newline_in_an_unknown_key_keeps_the_refusal_one_line(tmp_path):
    path = tmp_path / "x.toml"
    path.write_text('"\\u000A" = false\n')
    with pytest.raises(errors.InputFileError) as err:
        sweep_spec.build(sweep_spec.load_spec(path), f"sweep spec {path}")
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("text", ['command_file = "a\\u0000b"\n', "stop_time = " + "[" * 3000 + "]" * 3000 + "\n"],
                         ids=["nul", "nested"])
def test_load_spec_refuses_a_nul_and_a_nesting_too_deep(tmp_path, text):
    path = tmp_path / "x.toml"
    path.write_text(text)
    with pytest.raises(errors.InputFileError):
        sweep_spec.load_spec(path)


def test_a_sweep_stop_time_past_a_day_is_refused_before_anything_is_allocated():
    """A run's inputs are computed whole before it starts: 1e12 s would be 2e14 samples."""
    spec = {"scenario": "small-step", "stop_time": 1e12, "grid": {"RateLoop.k_rate": [1.0]}}
    with pytest.raises(errors.InputFileError, match=r"stop_time = 1000000000000.0 is not allowed; allowed: "
                                                    r"0.005 to 86400"):
        sweep_spec.build(spec, "sweep spec x.toml")
