"""fmus/testbed.ssp as a complete SSP 1.0 package that third-party tools accept."""

import subprocess
import sys
import zipfile
from xml.etree import ElementTree as ET

import pytest
from fmpy import read_model_description
from fmpy.ssp.ssd import read_ssd, read_ssv

from antenna_testbed.components.cores import parameters
from antenna_testbed.components.cores.parameters import COMPONENTS, SAMPLE_TIME
from antenna_testbed.components.cores.units import DEG
from antenna_testbed.orchestrator.engine.system import CONNECTIONS, NS, OSP_CONFIG, SYSTEM_INPUT, SystemFileError, derive_ssp, read_ssp


def ssd_root(ssp):
    with zipfile.ZipFile(ssp) as z:
        return ET.fromstring(z.read("SystemStructure.ssd"))


def model_descriptions(ssp, tmp_path):
    with zipfile.ZipFile(ssp) as z:
        return {c: read_model_description(z.extract(f"resources/{c}.fmu", tmp_path)) for c in COMPONENTS}


def test_the_ssd_and_every_ssv_validate_against_the_ssp_1_0_schema(ssp):
    ssd = read_ssd(str(ssp), validate=True)   # fmpy checks against SystemStructureDescription.xsd
    assert sorted(c.name for c in ssd.system.elements) == sorted(COMPONENTS)
    for comp in COMPONENTS:
        ps = read_ssv(str(ssp), resource=f"resources/{comp}.ssv", validate=True)
        assert ps.name == "default"


def test_components_connections_and_connector_units_match_the_fmus(ssp, tmp_path):
    root = ssd_root(ssp)
    mds = model_descriptions(ssp, tmp_path)
    fed = {(b, bc) for _, _, b, bc in CONNECTIONS}
    with zipfile.ZipFile(ssp) as z:
        names = set(z.namelist())
    for el in root.findall("ssd:System/ssd:Elements/ssd:Component", NS):
        comp = el.get("name")
        assert el.get("source") in names and el.get("type") == "application/x-fmu-sharedlibrary"
        variables = {v.name: v for v in mds[comp].modelVariables}
        declared = {}
        for c in el.findall("ssd:Connectors/ssd:Connector", NS):
            v = variables[c.get("name")]
            assert c.get("kind") == v.causality
            typ = c.find(f"ssc:{v.type}", NS)
            assert typ is not None, c.get("name")
            if v.type == "Real":
                assert typ.get("unit") == v.unit, c.get("name")
            declared[c.get("name")] = c.get("kind")
        # every parameter and output, every input a connection feeds; no unconnected input
        want = {n for n, v in variables.items() if v.causality in ("parameter", "output")}
        want |= {n for (cc, n) in fed if cc == comp}
        assert set(declared) == want, comp
    conns = [(c.get("startElement"), c.get("startConnector"), c.get("endElement"), c.get("endConnector"))
             for c in root.findall("ssd:System/ssd:Connections/ssd:Connection", NS)]
    assert sorted(conns) == sorted(CONNECTIONS)
    assert all(c[0] for c in conns), "a connection from the system itself is refused by libcosim and Ecos"


def test_units_are_declared_with_their_si_base_units(ssp, tmp_path):
    root = ssd_root(ssp)
    mds = model_descriptions(ssp, tmp_path)
    fmu_units = {u.name: u for md in mds.values() for u in md.unitDefinitions}
    units = {u.get("name"): u.find("ssc:BaseUnit", NS) for u in root.findall("ssd:Units/ssc:Unit", NS)}
    used = {t.get("unit") for t in root.iter() if t.tag.endswith("}Real") and t.get("unit")}
    assert used <= set(units)
    assert units["rad/s"].attrib == {"rad": "1", "s": "-1"}
    assert units["N.m"].attrib == {"kg": "1", "m": "2", "s": "-2"}
    for name, base in units.items():
        fu = fmu_units[name].baseUnit
        for attr in ("kg", "m", "s", "A", "K", "mol", "cd", "rad"):
            assert int(base.get(attr, 0)) == getattr(fu, attr), (name, attr)


def test_parameter_sets_hold_the_default_values_with_units(ssp):
    system = read_ssp(ssp)
    for comp in COMPONENTS:
        assert system.parameters[comp] == parameters.defaults(comp)
    with zipfile.ZipFile(ssp) as z:
        ssv = ET.fromstring(z.read("resources/RateLoop.ssv"))
    k_rp = [p for p in ssv.iter(f"{{{NS['ssv']}}}Parameter") if p.get("name") == "k_rp"][0]
    assert k_rp.find("ssv:Real", NS).attrib == {"value": "1.475", "unit": "N.m.s/rad"}


def test_default_experiment_and_the_5ms_step_libcosim_reads(ssp):
    root = ssd_root(ssp)
    de = root.find("ssd:DefaultExperiment", NS)
    assert float(de.get("startTime")) == 0.0 and float(de.get("stopTime")) == 10.0
    ann = de.find("ssd:Annotations/ssc:Annotation", NS)
    assert ann.get("type") == "com.opensimulationplatform"
    alg = ann.find("osp:Algorithm/osp:FixedStepAlgorithm", NS)
    assert float(alg.get("baseStepSize")) == SAMPLE_TIME
    assert read_ssp(ssp).step_size == SAMPLE_TIME


def test_the_system_input_is_declared_for_the_orchestrator(ssp):
    system = read_ssp(ssp)
    assert system.inputs == [SYSTEM_INPUT]
    assert sorted(system.connections) == sorted(CONNECTIONS)


def test_the_package_carries_an_osp_system_structure_file(ssp):
    with zipfile.ZipFile(ssp) as z:
        osp = ET.fromstring(z.read(OSP_CONFIG))
        names = set(z.namelist())
    ns = {"o": "http://opensimulationplatform.com/MSMI/OSPSystemStructure"}
    assert float(osp.find("o:BaseStepSize", ns).text) == SAMPLE_TIME
    sims = {s.get("name"): s for s in osp.findall("o:Simulators/o:Simulator", ns)}
    assert set(sims) == set(COMPONENTS)
    for name, s in sims.items():
        assert f"resources/{s.get('source')}" in names
    k_rate = [iv for iv in sims["RateLoop"].iter(f"{{{ns['o']}}}InitialValue") if iv.get("variable") == "k_rate"]
    assert float(k_rate[0].find("o:Real", ns).get("value")) == parameters.defaults("RateLoop")["k_rate"]
    conns = [tuple((v.get("simulator"), v.get("name")) for v in c.findall("o:Variable", ns))
             for c in osp.findall("o:Connections/o:VariableConnection", ns)]
    assert sorted((a[0], a[1], b[0], b[1]) for a, b in conns) == sorted(CONNECTIONS)


def test_a_derived_package_carries_other_values_and_a_start_value(ssp, tmp_path):
    out = derive_ssp(ssp, tmp_path / "x.ssp", {"RateLoop": {"k_rate": 0.3}}, name="jacobi-stable",
                     start_values={"PositionController": {"position_command": 0.02 * DEG}})
    read_ssd(str(out), validate=True)
    ps = read_ssv(str(out), resource="resources/PositionController.ssv", validate=True)
    assert ps.name == "jacobi-stable"
    system = read_ssp(out)
    assert system.parameters["RateLoop"]["k_rate"] == 0.3
    assert system.parameters["PositionController"] == parameters.defaults("PositionController")
    assert system.start_values == {"PositionController": {"position_command": 0.02 * DEG}}
    with pytest.raises(SystemFileError, match="has no input"):
        derive_ssp(ssp, tmp_path / "y.ssp", start_values={"PositionController": {"k_p": 1.0}})
    assert not (tmp_path / "y.ssp").exists() and not (tmp_path / "y.ssp.part").exists()


def test_the_derive_command_line(ssp, tmp_path):
    dest = tmp_path / "small.ssp"
    proc = subprocess.run([sys.executable, "-m", "antenna_testbed.orchestrator.engine.system", str(ssp), str(dest),
                           "--set", "RateLoop.k_rate=0.3", "--start", "PositionController.position_command=0.02",
                           "--name", "jacobi-stable"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    system = read_ssp(dest)
    assert system.start_values["PositionController"]["position_command"] == 0.02 * DEG
    bad = subprocess.run([sys.executable, "-m", "antenna_testbed.orchestrator.engine.system", str(ssp), str(tmp_path / "z.ssp"),
                          "--start", "PositionController.nothing=1"], capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "has no input 'nothing'" in bad.stderr


def test_a_package_with_a_system_connector_still_reads(ssp, tmp_path):
    """Packages written before the annotation wired the command from a system connector."""
    root = ssd_root(ssp)
    sysel = root.find("ssd:System", NS)
    for ann in sysel.findall("ssd:Annotations", NS):
        sysel.remove(ann)
    conns = ET.Element(f"{{{NS['ssd']}}}Connectors")
    c = ET.SubElement(conns, f"{{{NS['ssd']}}}Connector", {"name": "position_command", "kind": "input"})
    ET.SubElement(c, f"{{{NS['ssc']}}}Real", {"unit": "rad"})
    sysel.insert(0, conns)
    ET.SubElement(sysel.find("ssd:Connections", NS), f"{{{NS['ssd']}}}Connection",
                  {"startConnector": "position_command", "endElement": "PositionController",
                   "endConnector": "position_command"})
    old = tmp_path / "old.ssp"
    with zipfile.ZipFile(ssp) as src, zipfile.ZipFile(old, "w") as dst:
        for item in src.namelist():
            data = ET.tostring(root) if item == "SystemStructure.ssd" else src.read(item)
            dst.writestr(item, data)
    system = read_ssp(old)
    assert system.inputs == [SYSTEM_INPUT]
    assert sorted(system.connections) == sorted(CONNECTIONS)


def test_omsimulators_annotation_comes_first_with_a_5ms_fixed_step_master(ssp):
    """OMSimulator's importer reads the system's master from its own annotation, and only from the
    first annotation of the system; without it its command line cannot open the package."""
    first = ssd_root(ssp).find("ssd:System/ssd:Annotations/ssc:Annotation", NS)
    assert first.get("type") == "org.openmodelica"
    master = first.find("oms:Annotations/oms:SimulationInformation/oms:FixedStepMaster", NS)
    assert master is not None and float(master.get("stepSize")) == SAMPLE_TIME
    assert master.get("description") == "oms-ma"


def test_every_parameter_set_defines_the_units_it_uses(ssp):
    with zipfile.ZipFile(ssp) as z:
        for comp in COMPONENTS:
            root = ET.fromstring(z.read(f"resources/{comp}.ssv"))
            used = {r.get("unit") for r in root.iter(f"{{{NS['ssv']}}}Real") if r.get("unit")}
            defined = {u.get("name"): u.find("ssc:BaseUnit", NS) for u in root.findall("ssv:Units/ssc:Unit", NS)}
            assert used and used == set(defined), comp
    assert defined["N.m"].attrib == {"kg": "1", "m": "2", "s": "-2"}       # Backlash's T_max


def test_the_package_names_the_guid_of_each_fmu(ssp, tmp_path):
    system = read_ssp(ssp)
    mds = model_descriptions(ssp, tmp_path)
    assert system.guids == {c: md.guid for c, md in mds.items()}


@pytest.mark.parametrize("source", ["/etc/Plant.fmu", "../Plant.fmu", "resources/../../Plant.fmu"])
def test_a_component_source_outside_the_package_is_refused(ssp, tmp_path, source):
    bad = tmp_path / "bad.ssp"
    with zipfile.ZipFile(ssp) as src, zipfile.ZipFile(bad, "w") as out:
        for item in src.infolist():
            data = src.read(item)
            if item.filename == "SystemStructure.ssd":
                data = data.replace(b'source="resources/Plant.fmu"', f'source="{source}"'.encode())
            out.writestr(item, data)
    with pytest.raises(SystemFileError, match="not a path inside the package"):
        read_ssp(bad)


def test_an_ssv_value_in_the_parameters_display_unit_is_converted(ssp, tmp_path):
    """SSP 1.0: a parameter value is in the unit its element names. A set written by another tool in
    degrees (deg/s) gives the same SI value as the package's own in rad/s."""
    from antenna_testbed.orchestrator.engine.system import read_ssp

    other = tmp_path / "deg.ssp"
    with zipfile.ZipFile(ssp) as zin, zipfile.ZipFile(other, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "resources/PositionController.ssv":
                data = data.replace(b'<ssv:Real value="0.024434609527920613" unit="rad/s" />',
                                    b'<ssv:Real value="1.1" unit="deg/s" />')
            zout.writestr(item, data)
    assert read_ssp(other).parameters["PositionController"]["v_max"] == 1.1 * DEG
    assert read_ssp(ssp).parameters["PositionController"]["v_max"] == 0.024434609527920613
