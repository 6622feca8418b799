"""The system description: components, connections and parameter values.

One description serves every master: ``testbed build`` writes it as the SSP 1.0
package ``fmus/testbed.ssp`` (SystemStructure.ssd, one SSV parameter set per
component, the four FMUs under ``resources/``), and the orchestrator runs from
that package. The system has one input connector, ``position_command`` (rad),
wired to ``PositionController.position_command``.
"""

from dataclasses import dataclass, field
import io
import math
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

from components import parameters
from components.parameters import SAMPLE_TIME

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
}
for _prefix, _uri in NS.items():
    ET.register_namespace(_prefix, _uri)

SYSTEM = "testbed"
SYSTEM_INPUT = ("position_command", "rad", "PositionController", "position_command")

CONNECTIONS = (
    # (start component, start connector, end component, end connector)
    ("Plant", "encoder_position", "PositionController", "encoder_position"),
    ("PositionController", "rate_command", "RateLoop", "rate_command"),
    ("Plant", "motor_rate", "RateLoop", "rate_feedback"),
    ("RateLoop", "torque_command", "Backlash", "torque_command"),
    ("Backlash", "torque_command_1", "Plant", "torque_command_1"),
    ("Backlash", "torque_command_2", "Plant", "torque_command_2"),
)


class SystemFileError(ValueError):
    """A system description or package that cannot be used."""


@dataclass
class System:
    """Components (name -> FMU path inside the package), connections, parameter values (SI)."""

    components: dict
    connections: list
    parameters: dict = field(default_factory=dict)
    step_size: float = SAMPLE_TIME
    start_time: float = 0.0
    stop_time: float = 10.0
    inputs: list = field(default_factory=lambda: [SYSTEM_INPUT])


def default_system():
    return System(
        components={name: f"resources/{name}.fmu" for name in parameters.COMPONENTS},
        connections=list(CONNECTIONS),
        parameters={name: parameters.defaults(name) for name in parameters.COMPONENTS},
    )


# ---------------------------------------------------------------- writing
def _q(prefix, tag):
    return f"{{{NS[prefix]}}}{tag}"


def ssv_xml(component, values):
    """An SSV parameter set with one component's parameter values."""
    root = ET.Element(_q("ssv", "ParameterSet"), {"version": "1.0", "name": component})
    params = ET.SubElement(root, _q("ssv", "Parameters"))
    table = parameters.table(component)
    for name, value in values.items():
        p = ET.SubElement(params, _q("ssv", "Parameter"), {"name": name})
        kind = table[name].kind
        if kind == "Boolean":
            ET.SubElement(p, _q("ssv", "Boolean"), {"value": "true" if value else "false"})
        elif kind == "Integer":
            ET.SubElement(p, _q("ssv", "Integer"), {"value": str(int(value))})
        else:
            attrib = {"value": repr(float(value))}
            if table[name].unit:
                attrib["unit"] = table[name].unit
            ET.SubElement(p, _q("ssv", "Real"), attrib)
    return root


def ssd_xml(system, model_descriptions):
    """SystemStructure.ssd for ``system``; ``model_descriptions`` maps component -> fmpy ModelDescription."""
    root = ET.Element(_q("ssd", "SystemStructureDescription"), {"version": "1.0", "name": SYSTEM})
    sysel = ET.SubElement(root, _q("ssd", "System"), {"name": SYSTEM})
    units = set()
    conns = ET.SubElement(sysel, _q("ssd", "Connectors"))
    for name, unit, _, _ in system.inputs:
        c = ET.SubElement(conns, _q("ssd", "Connector"), {"name": name, "kind": "input"})
        ET.SubElement(c, _q("ssc", "Real"), {"unit": unit})
        units.add(unit)
    elements = ET.SubElement(sysel, _q("ssd", "Elements"))
    for comp, source in system.components.items():
        md = model_descriptions[comp]
        el = ET.SubElement(elements, _q("ssd", "Component"),
                           {"name": comp, "type": "application/x-fmu-sharedlibrary", "source": source})
        cs = ET.SubElement(el, _q("ssd", "Connectors"))
        for v in md.modelVariables:
            if v.causality in ("input", "output", "parameter"):
                c = ET.SubElement(cs, _q("ssd", "Connector"), {"name": v.name, "kind": v.causality})
                tag = {"Real": "Real", "Integer": "Integer", "Boolean": "Boolean"}[v.type]
                attrib = {"unit": v.unit} if v.type == "Real" and v.unit else {}
                ET.SubElement(c, _q("ssc", tag), attrib)
                if attrib:
                    units.add(v.unit)
        pb = ET.SubElement(el, _q("ssd", "ParameterBindings"))
        ET.SubElement(pb, _q("ssd", "ParameterBinding"), {"source": f"resources/{comp}.ssv"})
    cel = ET.SubElement(sysel, _q("ssd", "Connections"))
    for name, _, end, end_conn in system.inputs:
        ET.SubElement(cel, _q("ssd", "Connection"),
                      {"startConnector": name, "endElement": end, "endConnector": end_conn})
    for a, ac, b, bc in system.connections:
        ET.SubElement(cel, _q("ssd", "Connection"),
                      {"startElement": a, "startConnector": ac, "endElement": b, "endConnector": bc})
    # units on connectors are declared once, with their SI base units
    uel = ET.SubElement(root, _q("ssd", "Units"))
    unit_defs = {}
    for md in model_descriptions.values():
        for u in md.unitDefinitions:
            unit_defs[u.name] = u
    for name in sorted(units):
        u = unit_defs.get(name)
        ue = ET.SubElement(uel, _q("ssc", "Unit"), {"name": name})
        base = {}
        if u is not None and u.baseUnit is not None:
            for attr in ("kg", "m", "s", "A", "K", "mol", "cd", "rad"):
                exp = getattr(u.baseUnit, attr, 0)
                if exp:
                    base[attr] = str(exp)
            if u.baseUnit.factor != 1.0:
                base["factor"] = repr(u.baseUnit.factor)
        ET.SubElement(ue, _q("ssc", "BaseUnit"), base)
    ET.SubElement(root, _q("ssd", "DefaultExperiment"),
                  {"startTime": repr(system.start_time), "stopTime": repr(system.stop_time)})
    ann = ET.SubElement(root, _q("ssd", "Annotations"))
    a = ET.SubElement(ann, _q("ssc", "Annotation"), {"type": "com.opensimulationplatform"})
    info = ET.SubElement(a, _q("osp", "SimulationInformation"))
    ET.SubElement(info, _q("osp", "FixedStepMaster"),
                  {"description": "FixedStepAlgorithm", "stepSize": repr(system.step_size)})
    return root


def _xml_bytes(root):
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def write_ssp(system, fmu_files, path):
    """Write the SSP package ``path`` (atomically: a temporary file renamed into place)."""
    from fmpy import read_model_description

    path = Path(path)
    mds = {c: read_model_description(str(fmu_files[c])) for c in system.components}
    tmp = path.with_name(path.name + ".part")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("SystemStructure.ssd", _xml_bytes(ssd_xml(system, mds)))
        for comp, source in system.components.items():
            z.write(fmu_files[comp], source)
            z.writestr(f"resources/{comp}.ssv", _xml_bytes(ssv_xml(comp, system.parameters[comp])))
    tmp.replace(path)
    return path


# ---------------------------------------------------------------- reading
def _value(el):
    for tag in ("Real", "Integer", "Boolean"):
        v = el.find(f"ssv:{tag}", NS)
        if v is not None:
            raw = v.get("value")
            if tag == "Boolean":
                return raw.strip().lower() in ("true", "1")
            return int(raw) if tag == "Integer" else float(raw)
    raise SystemFileError(f"parameter {el.get('name')!r} has no Real, Integer or Boolean value")


def read_ssp(path):
    """Read the system from an SSP package; returns a System (sources relative to the package)."""
    path = Path(path)
    if not path.is_file():
        raise SystemFileError(f"system file {path} not found; run 'testbed build' to create it")
    try:
        with zipfile.ZipFile(path) as z:
            ssd = ET.fromstring(z.read("SystemStructure.ssd"))
            sysel = ssd.find("ssd:System", NS)
            components, params = {}, {}
            for el in sysel.findall("ssd:Elements/ssd:Component", NS):
                name, source = el.get("name"), el.get("source")
                if source not in z.namelist():
                    raise SystemFileError(f"{path}: component {name} refers to {source}, which is not in the package")
                components[name] = source
                params[name] = {}
                for b in el.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
                    src = b.get("source")
                    ps = ET.fromstring(z.read(src)) if src else b.find("ssd:ParameterValues/ssv:ParameterSet", NS)
                    for p in ps.findall("ssv:Parameters/ssv:Parameter", NS):
                        params[name][p.get("name")] = _value(p)
            conns, inputs = [], []
            sys_conn = {c.get("name"): c for c in sysel.findall("ssd:Connectors/ssd:Connector", NS)}
            for c in sysel.findall("ssd:Connections/ssd:Connection", NS):
                a = c.get("startElement")
                if a is None:
                    conn = sys_conn[c.get("startConnector")]
                    real = conn.find("ssc:Real", NS)
                    inputs.append((c.get("startConnector"), real.get("unit") if real is not None else "",
                                   c.get("endElement"), c.get("endConnector")))
                else:
                    conns.append((a, c.get("startConnector"), c.get("endElement"), c.get("endConnector")))
            step = SAMPLE_TIME
            for m in ssd.iter(_q("osp", "FixedStepMaster")):
                step = float(m.get("stepSize"))
            de = ssd.find("ssd:DefaultExperiment", NS)
            start = float(de.get("startTime", 0.0)) if de is not None else 0.0
            stop = float(de.get("stopTime", 10.0)) if de is not None else 10.0
    except (zipfile.BadZipFile, KeyError, ET.ParseError, AttributeError) as err:
        raise SystemFileError(f"{path} is not a valid SSP package ({err}); rebuild it with 'testbed build'") from None
    return System(components, conns, params, step, start, stop, inputs)
