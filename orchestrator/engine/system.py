"""The system description: components, connections and parameter values.

One description serves every master: ``testbed build`` writes it as the SSP 1.0
package ``fmus/testbed.ssp``, and the orchestrator runs from that package. The same
writer makes a package of any wiring of ``components.cores.wiring`` (``write_package``):
``testbed build`` also writes ``fmus/testbed-wind.ssp`` (WIND: the paper's loop and the
Wind FMU) and ``fmus/testbed-lqg.ssp`` (LQG_WIND: LQGRateLoop in place of RateLoop, and
the Wind), ``PACKAGES``. A package holds

* ``SystemStructure.ssd``: the components, every connection, a connector
  with its unit for each parameter, each output and each connected input, the
  units with their SI base units, and the default experiment (start and stop
  time, and the 5 ms fixed step as the Open Simulation Platform annotation that
  libcosim reads);
* ``resources/<Component>.ssv``: one SSV parameter set per component (bound to it
  by a ParameterBinding), all named ``default`` so that a tool that selects sets
  by name (Ecos' ``--parameterSet default``) applies the four together;
* ``resources/<Component>.fmu``: the FMUs;
* ``resources/OspSystemStructure.xml``: the same system as an OSP system
  structure file, for libcosim's other loader.

The system has one input, ``position_command`` (rad), which drives
``PositionController.position_command``. It is declared in an annotation of the
system (type ``SYSTEM_INPUTS_ANNOTATION``), not as a system connector with a
connection: libcosim and Ecos refuse a connection whose start is the system
itself. For the same reason of portability the SSD declares no connector for an
FMU input that no connection feeds (``PositionController.position_command``,
``Plant.disturbance_torque``): a tool drives or parameterizes those through the
FMU's own variables (SSP allows a component to expose a subset of them), and
fmpy's SSP reader would otherwise wire an unconnected input to the last
connection it saw. See docs/INTEROP.md.

    python -m antenna_testbed.orchestrator.engine.system SRC.ssp DEST.ssp --set RateLoop.k_rate=0.3 \
        --set PositionController.anti_windup=true \
        [--start PositionController.position_command=0.02] [--name jacobi-stable]

writes a copy of a package with other parameter values, and optionally start
values of inputs (a constant command), for tools that take values only from the
package, such as the ecos command line. ``--design LQGDesign.design_wind_speed=1.3``
rebuilds the copy's LQGRateLoop FMU with another design (a build-time value), e.g. the
Jacobi-stable LQG (components.cores.parameters.JACOBI_STABLE_LQG, docs/LQG.md).
"""

import argparse
import contextlib
import math
import sys
import tempfile
import zipfile
import zlib
from dataclasses import dataclass, field, replace
from pathlib import Path
from xml.etree import ElementTree as ET

from antenna_testbed.components.cores import parameters
from antenna_testbed.components.cores.parameters import SAMPLE_TIME, ParameterError
from antenna_testbed.components.cores.wiring import LQG_WIND, TESTBED, WIND
from antenna_testbed.components.fmu.build import (
    DESIGNED,
    MODELS,
    TARGETS,
    build_fmu,
    fmu_sources_digest,
    sources_digest,
)
from antenna_testbed.orchestrator.engine.errors import ExportError, SystemFileError, TestbedError, UsageError
from antenna_testbed.orchestrator.engine.export import _temporary
from antenna_testbed.orchestrator.engine.options import parse_sets

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
    "tb": "urn:antenna-testbed-fmi:ssp-annotations",
    "oms": "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd",
}
OSP_CONFIG_NS = "http://opensimulationplatform.com/MSMI/OSPSystemStructure"
for _prefix, _uri in NS.items():
    ET.register_namespace(_prefix, _uri)

SYSTEM = "testbed"
SYSTEM_INPUT = ("position_command", "rad", *TESTBED.command)
SYSTEM_INPUTS_ANNOTATION = "antenna-testbed-fmi.system-inputs"
FMUS_ANNOTATION = "antenna-testbed-fmi.fmus"
OSP_ANNOTATION = "com.opensimulationplatform"
OMS_ANNOTATION = "org.openmodelica"
PARAMETER_SET = "default"
OSP_CONFIG = "resources/OspSystemStructure.xml"

CONNECTIONS = TESTBED.links
"""(start component, start connector, end component, end connector), from components.cores.wiring."""

PACKAGES = {"testbed.ssp": TESTBED, "testbed-wind.ssp": WIND, "testbed-lqg.ssp": LQG_WIND}
"""The packages ``testbed build`` writes into fmus/, each from a wiring of components.cores.wiring: the
default system (four FMUs), the paper's loop in the Wind's gusts, and the LQG rate controller
in the same gusts (issue 12, docs/LQG.md)."""

ROLES = (("Plant", "plant"), ("RateLoop", "rate loop"), ("LQGRateLoop", "LQG rate controller"),
         ("PositionController", "position controller"), ("Backlash", "backlash controller"))
"""How the system's description names each component, in the order it names them."""


def describe(components):
    """The system's description: what it models and which of the components it holds."""
    parts = [role for name, role in ROLES if name in components]
    text = ", ".join(parts[:-1]) + " and " + parts[-1] if len(parts) > 1 else "".join(parts)
    wind = ", with the Wind's gust torque on the antenna" if "Wind" in components else ""
    return f"Azimuth servo of the JPL array-antenna test bed (IPN PR 42-157): {text}{wind}, sampled at 5 ms"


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
    parameter_set: str = PARAMETER_SET
    start_values: dict = field(default_factory=dict)   # {component: {input: SI value}}, e.g. a step command
    guids: dict = field(default_factory=dict)          # {component: GUID of the FMU the package was written with}
    description: str = ""                              # the SSD's description of the system (describe())
    conversions: dict = field(default_factory=dict)    # {(a, ac, b, bc): Conversion} of the connections that
                                                       # convert their value (SSP units, LinearTransformation)

    def __post_init__(self):
        if not self.description:
            self.description = describe(self.components)


@dataclass(frozen=True)
class Conversion:
    """input = output * factor + offset; ``text`` says where it comes from, e.g. "rad to deg: value *
    57.29577951308232 + 0.0"."""

    factor: float
    offset: float
    text: str


def wiring_system(wiring):
    """The System of a wiring of components.cores.wiring: its components (in causal order), its links,
    the default parameter set of each component (components.cores.parameters) and its command as the
    system input ``position_command``."""
    wiring.check()
    return System(
        components={name: f"resources/{name}.fmu" for name in wiring.order},
        connections=list(wiring.links),
        parameters={name: parameters.defaults(name) for name in wiring.order},
        inputs=[("position_command", "rad", *wiring.command)],
    )


def default_system():
    """The default system, fmus/testbed.ssp: the test bed's four FMUs (components.cores.wiring.TESTBED)."""
    return wiring_system(TESTBED)


def write_package(wiring, fmu_files, path):
    """Write the SSP package of ``wiring`` to ``path``; ``fmu_files`` maps component -> its .fmu file."""
    missing = [name for name in wiring.order if name not in fmu_files]
    if missing:
        raise SystemFileError(f"{wiring.name}: no FMU file for {', '.join(missing)}; build "
                              f"{', '.join(missing)} first (testbed build builds them all)")
    return write_ssp(wiring_system(wiring), fmu_files, path)


def write_packages(fmu_files, dest):
    """Write every package of ``PACKAGES`` into the folder ``dest``; returns their paths."""
    return [write_package(wiring, fmu_files, Path(dest) / name) for name, wiring in PACKAGES.items()]


# ---------------------------------------------------------------- writing
def _q(prefix, tag):
    return f"{{{NS[prefix]}}}{tag}"


def ssv_xml(component, values, name=PARAMETER_SET, start_values=None, units=None, unit_definitions=None):
    """An SSV parameter set with one component's parameter values (names as in the FMU).

    ``start_values`` ({input: SI value}) are written after the parameters: SSP sets
    them as start values before initialization; ``units`` gives their units.
    ``unit_definitions`` ({unit: fmpy Unit}) defines the units in the set's own ssv:Units.
    """
    root = ET.Element(_q("ssv", "ParameterSet"), {"version": "1.0", "name": name})
    params = ET.SubElement(root, _q("ssv", "Parameters"))
    table = parameters.table(component)
    for pname, value in values.items():
        p = ET.SubElement(params, _q("ssv", "Parameter"), {"name": pname})
        kind = table[pname].kind
        if kind == "Boolean":
            ET.SubElement(p, _q("ssv", "Boolean"), {"value": "true" if value else "false"})
        elif kind == "Integer":
            ET.SubElement(p, _q("ssv", "Integer"), {"value": str(int(value))})
        else:
            attrib = {"value": repr(float(value))}
            if table[pname].unit:
                attrib["unit"] = table[pname].unit
            ET.SubElement(p, _q("ssv", "Real"), attrib)
    for vname, value in (start_values or {}).items():
        p = ET.SubElement(params, _q("ssv", "Parameter"), {"name": vname})
        attrib = {"value": repr(float(value))}
        if (units or {}).get(vname):
            attrib["unit"] = units[vname]
        ET.SubElement(p, _q("ssv", "Real"), attrib)
    # every unit a value names is defined in the set itself, with its SI base units
    used = sorted({r.get("unit") for r in root.iter(_q("ssv", "Real")) if r.get("unit")})
    if used:
        uel = ET.SubElement(root, _q("ssv", "Units"))
        for unit in used:
            _unit_element(uel, unit, (unit_definitions or {}).get(unit))
    return root


def _unit_element(parent, name, definition):
    """An ssc:Unit ``name`` with its SI base units, from an fmpy unit definition (or the FMUs' table)."""
    ue = ET.SubElement(parent, _q("ssc", "Unit"), {"name": name})
    base = {}
    if definition is not None and definition.baseUnit is not None:
        for attr in ("kg", "m", "s", "A", "K", "mol", "cd", "rad"):
            exp = getattr(definition.baseUnit, attr, 0)
            if exp:
                base[attr] = str(exp)
        if definition.baseUnit.factor != 1.0:
            base["factor"] = repr(definition.baseUnit.factor)
        if definition.baseUnit.offset:
            base["offset"] = repr(definition.baseUnit.offset)
    ET.SubElement(ue, _q("ssc", "BaseUnit"), base)
    return ue


def _connected_inputs(system):
    return {(b, bc) for _, _, b, bc in system.connections}


def ssd_xml(system, model_descriptions):
    """SystemStructure.ssd for ``system``; ``model_descriptions`` maps component -> fmpy ModelDescription."""
    root = ET.Element(_q("ssd", "SystemStructureDescription"), {"version": "1.0", "name": SYSTEM})
    sysel = ET.SubElement(root, _q("ssd", "System"), {"name": SYSTEM, "description": system.description})
    units = set()
    fed = _connected_inputs(system)
    elements = ET.SubElement(sysel, _q("ssd", "Elements"))
    for comp, source in system.components.items():
        md = model_descriptions[comp]
        el = ET.SubElement(elements, _q("ssd", "Component"),
                           {"name": comp, "type": "application/x-fmu-sharedlibrary", "source": source})
        if md.description:
            el.set("description", md.description)
        cs = ET.SubElement(el, _q("ssd", "Connectors"))
        for v in md.modelVariables:
            if v.causality not in ("input", "output", "parameter"):
                continue
            if v.causality == "input" and (comp, v.name) not in fed:
                continue  # driven through the FMU itself (module docstring)
            attrib = {"name": v.name, "kind": v.causality}
            if v.description:
                attrib["description"] = v.description
            c = ET.SubElement(cs, _q("ssd", "Connector"), attrib)
            tag = {"Real": "Real", "Integer": "Integer", "Boolean": "Boolean"}[v.type]
            tattr = {"unit": v.unit} if v.type == "Real" and v.unit else {}
            ET.SubElement(c, _q("ssc", tag), tattr)
            if tattr:
                units.add(v.unit)
        if system.parameters.get(comp) or system.start_values.get(comp):
            pb = ET.SubElement(el, _q("ssd", "ParameterBindings"))
            ET.SubElement(pb, _q("ssd", "ParameterBinding"),
                          {"type": "application/x-ssp-parameter-set", "source": f"resources/{comp}.ssv"})
    cel = ET.SubElement(sysel, _q("ssd", "Connections"))
    for a, ac, b, bc in system.connections:
        attrib = {"startElement": a, "startConnector": str(ac), "endElement": b, "endConnector": str(bc)}
        conv = system.conversions.get((a, ac, b, bc))
        if conv is not None:
            # the connectors carry the FMUs' own units here: the connection's whole conversion,
            # as a linear transformation instead of any unit conversion (a copy converts alike)
            attrib["suppressUnitConversion"] = "true"
        con = ET.SubElement(cel, _q("ssd", "Connection"), attrib)
        if conv is not None:
            ET.SubElement(con, _q("ssc", "LinearTransformation"),
                          {"factor": repr(conv.factor), "offset": repr(conv.offset)})
    ann = ET.SubElement(sysel, _q("ssd", "Annotations"))
    # OMSimulator's importer takes the system's master from its own annotation, and looks
    # only at the first annotation of the system: a fixed-step master at the 5 ms step
    a = ET.SubElement(ann, _q("ssc", "Annotation"), {"type": OMS_ANNOTATION})
    info = ET.SubElement(ET.SubElement(a, _q("oms", "Annotations")), _q("oms", "SimulationInformation"))
    ET.SubElement(info, _q("oms", "FixedStepMaster"), {"description": "oms-ma", "stepSize": repr(system.step_size),
                                                        "relativeTolerance": "0.0001"})
    # the system's inputs: which FMU input each drives (an annotation; see the module docstring)
    a = ET.SubElement(ann, _q("ssc", "Annotation"), {"type": SYSTEM_INPUTS_ANNOTATION})
    ins = ET.SubElement(a, _q("tb", "SystemInputs"))
    for name, unit, end, end_conn in system.inputs:
        ET.SubElement(ins, _q("tb", "Input"),
                      {"name": name, "unit": unit, "element": end, "connector": end_conn})
        if unit:
            units.add(unit)
    # the FMUs the package was written with: the master refuses a replaced (stale) one
    a = ET.SubElement(ann, _q("ssc", "Annotation"), {"type": FMUS_ANNOTATION})
    fmus = ET.SubElement(a, _q("tb", "FMUs"))
    for comp in system.components:
        ET.SubElement(fmus, _q("tb", "FMU"), {"component": comp, "guid": model_descriptions[comp].guid})
    # units on connectors are declared once, with their SI base units
    uel = ET.SubElement(root, _q("ssd", "Units"))
    unit_defs = {}
    for md in model_descriptions.values():
        for u in md.unitDefinitions:
            unit_defs[u.name] = u
    for name in sorted(units):
        _unit_element(uel, name, unit_defs.get(name))
    de = ET.SubElement(root, _q("ssd", "DefaultExperiment"),
                       {"startTime": repr(system.start_time), "stopTime": repr(system.stop_time)})
    dann = ET.SubElement(de, _q("ssd", "Annotations"))
    oa = ET.SubElement(dann, _q("ssc", "Annotation"), {"type": OSP_ANNOTATION})
    alg = ET.SubElement(oa, _q("osp", "Algorithm"))
    ET.SubElement(alg, _q("osp", "FixedStepAlgorithm"), {"baseStepSize": repr(system.step_size)})
    return root


def osp_config_xml(system, model_descriptions):
    """The system as an OSP system structure file (OspSystemStructure.xml, version 0.1).

    FMU sources are relative to the file, which lies beside the FMUs in ``resources/``.
    """
    q = lambda tag: f"{{{OSP_CONFIG_NS}}}{tag}"
    ET.register_namespace("", OSP_CONFIG_NS)
    try:
        root = ET.Element(q("OspSystemStructure"), {"version": "0.1"})
        ET.SubElement(root, q("StartTime")).text = repr(system.start_time)
        ET.SubElement(root, q("EndTime")).text = repr(system.stop_time)
        ET.SubElement(root, q("BaseStepSize")).text = repr(system.step_size)
        ET.SubElement(root, q("Algorithm")).text = "fixedStep"
        sims = ET.SubElement(root, q("Simulators"))
        for comp, source in system.components.items():
            s = ET.SubElement(sims, q("Simulator"), {"name": comp, "source": Path(source).name,
                                                      "stepSize": repr(system.step_size)})
            values = system.parameters.get(comp) or {}
            if values:
                ivs = ET.SubElement(s, q("InitialValues"))
                types = {v.name: v.type for v in model_descriptions[comp].modelVariables}
                for pname, value in values.items():
                    iv = ET.SubElement(ivs, q("InitialValue"), {"variable": pname})
                    kind = types.get(pname, "Real")
                    text = ("true" if value else "false") if kind == "Boolean" else (
                        str(int(value)) if kind == "Integer" else repr(float(value)))
                    ET.SubElement(iv, q(kind), {"value": text})
        conns = ET.SubElement(root, q("Connections"))
        for a, ac, b, bc in system.connections:
            vc = ET.SubElement(conns, q("VariableConnection"))
            ET.SubElement(vc, q("Variable"), {"simulator": a, "name": ac, "causality": "output"})
            ET.SubElement(vc, q("Variable"), {"simulator": b, "name": bc, "causality": "input"})
    finally:
        ET.register_namespace("osp", NS["osp"])
    return root


def _xml_bytes(root):
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def write_ssp(system, fmu_files, path):
    """Write the SSP package ``path`` (atomically: a temporary file renamed into place)."""
    from fmpy import read_model_description

    path = Path(path)
    mds = {c: read_model_description(str(fmu_files[c])) for c in system.components}

    check_destination(path)
    try:
        tmp = _temporary(path)
    except OSError as err:           # a folder without write access
        raise ExportError(f"{path} cannot be written: {err.strerror or err}; allowed: a package file in a folder "
                          f"with write access") from None
    try:
        with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr("SystemStructure.ssd", _xml_bytes(ssd_xml(system, mds)))
            for comp, source in system.components.items():
                z.write(fmu_files[comp], source)
                starts = system.start_values.get(comp) or {}
                if system.parameters.get(comp) or starts:
                    units = {v.name: v.unit for v in mds[comp].modelVariables}
                    unknown = sorted(n for n in starts if n not in units or
                                     [v.causality for v in mds[comp].modelVariables if v.name == n] != ["input"])
                    if unknown:
                        raise SystemFileError(f"{comp} has no input {', '.join(unknown)}")
                    z.writestr(f"resources/{comp}.ssv", _xml_bytes(ssv_xml(
                        comp, system.parameters.get(comp) or {}, system.parameter_set, starts, units,
                        {u.name: u for u in mds[comp].unitDefinitions})))
            z.writestr(OSP_CONFIG, _xml_bytes(osp_config_xml(system, mds)))
        try:
            tmp.replace(path)
        except OSError as err:       # a folder made where the package goes since the check
            raise ExportError(f"{path} cannot be written: {err.strerror or err}; allowed: a package file to "
                              f"write") from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def derive_ssp(src, dest, overrides=None, name=None, start_values=None, designs=None):
    """Copy the package ``src`` to ``dest`` with parameter ``overrides`` ({component: {name: SI value}}).

    ``start_values`` ({component: {input: SI value}}) adds start values of inputs to the
    parameter sets (a constant command for a tool without an input signal); ``name``
    renames the parameter sets (default: keep the source's name). ``designs`` ({model:
    {component: {name: SI value}}}, e.g. ``{"LQGRateLoop": {"LQGDesign": {"design_wind_speed":
    1.3}}}``) rebuilds a designed FMU of the package from this checkout with another design
    (components.fmu.build: its design is a build-time value, not a parameter) and puts it in the copy.
    """
    system = read_ssp(src)
    overrides = overrides or {}
    designs = designs or {}
    unknown = (set(overrides) | set(start_values or {})) - set(system.components)
    if unknown:
        raise SystemFileError(f"unknown component(s) {', '.join(sorted(unknown))}; "
                              f"allowed: {', '.join(system.components)}")

    absent = sorted(set(designs) - (set(DESIGNED) & set(system.components)))
    if absent:
        raise SystemFileError(f"no design to change for {', '.join(absent)}: allowed: the designed FMUs of the "
                              f"package ({', '.join(c for c in system.components if c in DESIGNED) or 'none'})")
    params = {c: dict(v) for c, v in system.parameters.items()}
    for comp, values in overrides.items():
        params.setdefault(comp, {}).update(values)
    starts = {c: dict(v) for c, v in system.start_values.items()}
    for comp, values in (start_values or {}).items():
        starts.setdefault(comp, {}).update(values)
    system = replace(system, parameters=params, parameter_set=name or system.parameter_set, start_values=starts)
    with tempfile.TemporaryDirectory(prefix="testbed_ssp_") as tmp:
        with zipfile.ZipFile(src) as z:
            fmus = {}
            for comp, source in system.components.items():
                fmus[comp] = Path(_extract(z, src, source, tmp))
        if designs:
            for model, design in designs.items():
                # the FMU's own binaries (the same for every build of this project) serve the rebuilt one
                with _member(src, system.components[model]), zipfile.ZipFile(fmus[model]) as z:
                    binaries = {platform: Path(z.extract(f"binaries/{platform}/{model}{suffix}", Path(tmp) / "bin"))
                                for platform, (_, suffix, _) in TARGETS.items()
                                if f"binaries/{platform}/{model}{suffix}" in z.namelist()}
                out = Path(tmp) / "designed"
                out.mkdir(exist_ok=True)
                fmus[model] = build_fmu(model, out, binaries=binaries if len(binaries) == len(TARGETS) else None,
                                        design=design)
        return write_ssp(system, fmus, dest)


# ---------------------------------------------------------------- reading
CORRUPT = (zipfile.BadZipFile, zlib.error, EOFError, NotImplementedError)
"""What reading a member of a zip file raises when its data is corrupt (a bad CRC, a broken deflate
stream, data that ends early) or in a compression this Python cannot read."""


@contextlib.contextmanager
def _member(path, name):
    """Reading the member ``name`` of the package ``path``: SystemFileError naming both when its data
    cannot be read."""
    try:
        yield
    except CORRUPT as err:
        raise SystemFileError(f"{path}: its member {_shown(name)} is corrupt ({' '.join(str(err).split())}); "
                              f"allowed: a package as 'testbed build' writes it (rebuild it)") from None


def _read(z, path, name):
    """The bytes of the member ``name`` of the open package ``z`` (the file ``path``)."""
    with _member(path, name):
        return z.read(name)


def _extract(z, path, name, folder):
    """The member ``name`` of the open package ``z`` (the file ``path``) extracted into ``folder``."""
    with _member(path, name):
        return z.extract(name, folder)


def _tag(element):
    """An element's tag as the SSP files write it: ``ssv:ParameterSet``, or as it is in another namespace."""
    uri, brace, local = element.tag.rpartition("}")
    prefix = next((p for p, u in NS.items() if u == uri[1:]), None) if brace else None
    return _shown(f"{prefix}:{local}" if prefix else element.tag)


def _given(el):
    """An SSV parameter's value as its file gives it, for a message: ``'1.2'``, ``'1.4' deg/s``."""
    v = next((v for v in el if v.tag.startswith(f"{{{NS['ssv']}}}")), None)
    if v is None:
        return "no value"
    unit = v.get("unit")
    return repr(v.get("value")) + (f" {_shown(unit)}" if unit and unit != "1" else "")


def _value(el, where):
    """The value of an SSV parameter element; SystemFileError naming ``where`` if it is not one."""
    for tag in ("Real", "Integer", "Boolean"):
        v = el.find(f"ssv:{tag}", NS)
        if v is not None:
            raw = v.get("value")
            name = el.get("name")
            if raw is None:
                raise SystemFileError(f"{where}: parameter {name!r} has no value")
            if tag == "Boolean":
                low = raw.strip().lower()
                if low not in ("true", "false", "1", "0"):
                    raise SystemFileError(f"{where}: parameter {name!r} = {raw!r} is not a Boolean; allowed: "
                                          f"true, false")
                return low in ("true", "1")
            try:
                value = int(raw) if tag == "Integer" and "_" not in raw else parameters.number(raw)
            except ValueError:
                raise SystemFileError(f"{where}: parameter {name!r} = {raw!r} is not {'an integer' if tag == 'Integer' else 'a number'}") from None
            if tag == "Real" and not math.isfinite(value):
                raise SystemFileError(f"{where}: parameter {name!r} = {raw!r} is not finite")
            if tag == "Integer" and not -2 ** 31 <= value < 2 ** 31:
                raise SystemFileError(f"{where}: parameter {name!r} = {raw!r} is not allowed; allowed: an ssv:Integer "
                                      f"from -2147483648 to 2147483647 (FMI 2.0's 32-bit fmi2Integer)")
            return value
    raise SystemFileError(f"{where}: parameter {el.get('name')!r} has no Real, Integer or Boolean value")


def _as_parameter(el, value, p, where):
    """An SSV value of the parameter ``p`` in its SI unit: its type must be the parameter's (an
    ssv:Boolean is no Real), and a unit other than the SI one is converted when it is the
    parameter's display unit (SSP 1.0: a value is in the unit it names), else refused."""
    tag = next(t for t in ("Real", "Integer", "Boolean") if el.find(f"ssv:{t}", NS) is not None)
    if tag != p.kind:
        raise SystemFileError(f"{where}: parameter {p.name!r} is {p.kind}, but its value is an ssv:{tag}; allowed: "
                              f"ssv:{p.kind}")
    unit = el.find(f"ssv:{tag}", NS).get("unit")
    if unit is None or tag != "Real" or unit == (p.unit or "1"):
        return value
    if p.display_unit and unit == p.display_unit:
        return parameters.from_display(value, p.unit, p.display_unit)
    allowed = " or ".join(u for u in (p.unit or "1", p.display_unit) if u)
    raise SystemFileError(f"{where}: parameter {p.name!r} = {value!r} is given in {unit!r}; allowed: {allowed}")


def read_ssp(path):
    """Read the system from an SSP package; returns a System (sources relative to the package).

    A connection that converts its value (connectors of different units, an ssc:LinearTransformation:
    ``_connection_conversion``) has its ``Conversion`` in ``System.conversions``."""
    path = Path(path)
    if not path.is_file():
        raise SystemFileError(f"system file {path} not found; run 'testbed build' to create it")
    try:
        with zipfile.ZipFile(path) as z:
            ssd = ET.fromstring(_read(z, path, "SystemStructure.ssd"))
            sysel = ssd.find("ssd:System", NS)
            components, params, starts = {}, {}, {}
            units = {}          # (component, connector) -> unit of its ssc:Real
            types = {}          # (component, connector) -> its type (Real, Integer, ...)
            set_name = PARAMETER_SET
            for el in sysel.findall("ssd:Elements/ssd:Component", NS):
                name, source = el.get("name"), el.get("source")
                if not name:
                    raise SystemFileError(f"{path}: a component (source {source!r}) has no name; allowed: a "
                                          f"component with a name attribute")
                for conn in el.findall("ssd:Connectors/ssd:Connector", NS):
                    real = conn.find("ssc:Real", NS)
                    if real is not None and real.get("unit"):
                        units[(name, conn.get("name"))] = real.get("unit")
                    kind = next((t.tag.rpartition("}")[2] for t in conn if t.tag.startswith(f"{{{NS['ssc']}}}")),
                                None)
                    if kind:
                        types[(name, conn.get("name"))] = kind
                if not _inside(source):
                    raise SystemFileError(f"{path}: component {_shown(name)} refers to {source!r}, which is not a path "
                                          f"inside the package; an FMU must lie in the package itself")
                if source not in z.namelist():
                    raise SystemFileError(f"{path}: component {_shown(name)} refers to {_shown(source)}, which is not in the package")
                if name in components:
                    raise SystemFileError(f"{path}: two components are named {name!r}; allowed: one component "
                                          f"of each name")
                components[name] = source
                params[name] = {}
                table = parameters.table(name) if name in parameters.PARAMETERS else {}
                for b in el.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
                    src = b.get("source")
                    if src and not _inside(src):
                        raise SystemFileError(f"{path}: the parameter set of {_shown(name)} is {src!r}, which is not a "
                                              f"path inside the package")
                    ps = ET.fromstring(_read(z, path, src)) if src else \
                        b.find("ssd:ParameterValues/ssv:ParameterSet", NS)
                    file = f"{path}:{_shown(src)}" if src else f"{path} ({_shown(name)})"
                    if ps is not None and ps.tag != _q("ssv", "ParameterSet"):
                        raise SystemFileError(f"{file}: the root element is {_tag(ps)}, not ssv:ParameterSet; allowed: "
                                              f"an SSV parameter set (ssv:ParameterSet of {NS['ssv']})")
                    set_name = ps.get("name") or set_name
                    given = {}      # name -> the first element that gives it
                    for p in ps.findall("ssv:Parameters/ssv:Parameter", NS):
                        pname = p.get("name")
                        if pname in given:
                            raise SystemFileError(f"{file}: parameter {pname!r} is given twice, "
                                                  f"{_given(given[pname])} and {_given(p)}; allowed: one value of "
                                                  f"each parameter in a set")
                        given[pname] = p
                        value = _value(p, file)
                        # names of the parameter table are parameters; others are start values of inputs
                        if table and pname in table:
                            value = _as_parameter(p, value, table[pname], file)
                            try:
                                params[name][pname] = parameters.check(name, pname, value)
                            except parameters.ParameterError as err:
                                raise SystemFileError(f"{file}: {err}") from None
                        elif not table:
                            params[name][pname] = value
                        else:
                            starts.setdefault(name, {})[pname] = value
            conns, inputs = [], []
            elements = {}       # (a, ac, b, bc) -> its ssd:Connection
            sys_conn = {c.get("name"): c for c in sysel.findall("ssd:Connectors/ssd:Connector", NS)}
            for c in sysel.findall("ssd:Connections/ssd:Connection", NS):
                a = c.get("startElement")
                if a is None:  # a system connector (packages written before the annotation)
                    real = sys_conn[c.get("startConnector")].find("ssc:Real", NS)
                    inputs.append((c.get("startConnector"), real.get("unit") if real is not None else "",
                                   c.get("endElement"), c.get("endConnector")))
                else:
                    conns.append((a, c.get("startConnector"), c.get("endElement"), c.get("endConnector")))
                    elements[conns[-1]] = c
            guids = {}
            for ann in sysel.findall("ssd:Annotations/ssc:Annotation", NS):
                if ann.get("type") == SYSTEM_INPUTS_ANNOTATION:
                    for i in ann.iter(_q("tb", "Input")):
                        inputs.append((i.get("name"), i.get("unit", ""), i.get("element"), i.get("connector")))
                elif ann.get("type") == FMUS_ANNOTATION:
                    for f in ann.iter(_q("tb", "FMU")):
                        if not f.get("component") or not f.get("guid"):
                            raise SystemFileError(f"{path}: an FMU of the {FMUS_ANNOTATION} annotation names no "
                                                  f"{'component' if not f.get('component') else 'GUID'}; allowed: "
                                                  f"tb:FMU with a component and a guid")
                        guids[f.get("component")] = f.get("guid")
            step = SAMPLE_TIME
            for m in ssd.iter(_q("osp", "FixedStepMaster")):  # older packages
                step = _seconds(path, "osp:FixedStepMaster stepSize", m.get("stepSize"), positive=True)
            de = ssd.find("ssd:DefaultExperiment", NS)
            if de is not None:
                for m in de.iter(_q("osp", "FixedStepAlgorithm")):
                    step = _seconds(path, "osp:FixedStepAlgorithm baseStepSize", m.get("baseStepSize"), positive=True)
            start = _seconds(path, "DefaultExperiment startTime", de.get("startTime", "0")) if de is not None else 0.0
            stop = _seconds(path, "DefaultExperiment stopTime", de.get("stopTime", "10")) if de is not None else 10.0
            if not components:
                raise SystemFileError(f"{path}: the system has no components; allowed: a system of the FMUs in "
                                      f"the package (ssd:Elements/ssd:Component)")
            fed, conversions = {}, {}
            unit_defs = _unit_definitions(ssd)
            for a, ac, b, bc in conns:
                link = f"{_shown(a)}.{_shown(ac)} -> {_shown(b)}.{_shown(bc)}"
                for element, connector in ((a, ac), (b, bc)):
                    if element not in components:
                        raise SystemFileError(f"{path}: a connection {link} names the element "
                                              f"{element!r}, which is not a component of the system; "
                                              f"components: {', '.join(map(_shown, components))}")
                    if not connector:
                        raise SystemFileError(f"{path}: a connection {link} names no connector of "
                                              f"{_shown(element)}; allowed: a startConnector and an endConnector")
                if (b, bc) in fed:
                    raise SystemFileError(f"{path}: the input {_shown(b)}.{_shown(bc)} is fed by two connections, from {fed[(b, bc)]} "
                                          f"and from {_shown(a)}.{_shown(ac)}; allowed: one connection into an input")
                fed[(b, bc)] = f"{_shown(a)}.{_shown(ac)}"
                conv = _connection_conversion(path, elements[(a, ac, b, bc)], (a, ac, b, bc), units, types, unit_defs)
                if conv is not None:
                    conversions[(a, ac, b, bc)] = conv
            names = set()
            for name, _, element, connector in inputs:
                what = f"{path}: the system input {name!r} (into {_shown(element)}.{_shown(connector)})"
                if not name or not connector or element not in components:
                    raise SystemFileError(f"{what} names no input of a component; allowed: a name, and the element "
                                          f"and connector of a component's input; components: "
                                          f"{', '.join(map(_shown, components))}")
                if name in names:
                    raise SystemFileError(f"{what}: two system inputs are named {name!r}; allowed: one of each name")
                if (element, connector) in fed:
                    raise SystemFileError(f"{what}: the input {_shown(element)}.{_shown(connector)} is fed by {fed[(element, connector)]} "
                                          f"too; allowed: one source for an input")
                names.add(name)
                fed[(element, connector)] = f"the system input {name!r}"
    except (zipfile.BadZipFile, KeyError, ET.ParseError, AttributeError, TypeError) as err:
        raise SystemFileError(f"{path} is not a valid SSP package ({err}); rebuild it with 'testbed build'") from None
    return System(components, conns, params, step, start, stop, inputs, set_name, starts, guids,
                  sysel.get("description") or "", conversions)


BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
"""The SI base units of an ssc:BaseUnit, whose exponents give a unit's dimension."""

MAPPINGS = {"BooleanMappingTransformation": "Boolean", "IntegerMappingTransformation": "Integer",
            "EnumerationMappingTransformation": "Enumeration"}
"""SSP 1.0's other transformations of a connection, and the values each maps."""


def _unit_definitions(ssd):
    """{unit name: [ssc:BaseUnit element, ...]} of the SSD's ssd:Units (a list: a name may be given twice)."""
    out = {}
    for u in ssd.findall("ssd:Units/ssc:Unit", NS):
        out.setdefault(u.get("name"), []).append(u.find("ssc:BaseUnit", NS))
    return out


def _base_unit(path, name, definitions):
    """(exponents, factor, offset) of the unit ``name`` from its ssc:BaseUnit, or None when the SSD does
    not define it; SystemFileError when the definition is no number or given twice differently."""
    found = []
    for base in definitions.get(name, []):
        attrib = {} if base is None else base.attrib
        exps = []
        for unit in BASE_UNITS:
            raw = attrib.get(unit, "0")
            try:
                if "_" in raw:
                    raise ValueError(raw)
                exps.append(int(raw.strip()))
            except ValueError:
                raise SystemFileError(f"{path}: the unit {name!r} has the exponent {unit} = {raw!r}, which is not "
                                      f"a whole number; allowed: ssc:BaseUnit exponents that are whole numbers") from None
        values = []
        for what, default in (("factor", "1"), ("offset", "0")):
            raw = attrib.get(what, default)
            try:
                value = float(raw) if "_" not in raw else math.nan
            except ValueError:
                value = math.nan
            if not math.isfinite(value) or what == "factor" and value == 0:
                allowed = "a finite number other than 0" if what == "factor" else "a finite number"
                raise SystemFileError(f"{path}: the unit {name!r} has the {what} {raw!r}; allowed: {allowed}")
            values.append(value)
        found.append((tuple(exps), *values))
    if len(set(found)) > 1:
        raise SystemFileError(f"{path}: the unit {name!r} is defined {len(found)} times, differently; allowed: one "
                              f"definition of each unit in ssd:Units")
    return found[0] if found else None


def _dimension(exps):
    """The SI base-unit exponents as a unit, e.g. "rad.s-1" (or "1")."""
    return ".".join(f"{u}{e if e != 1 else ''}" for u, e in zip(BASE_UNITS, exps) if e) or "1"


def _connection_conversion(path, element, link, units, types, definitions):
    """The ``Conversion`` of one connection of the SSD (SSP 1.0, ssd:Connection), or None when it
    carries the value unchanged.

    Connectors of different units convert through their ssc:BaseUnit definitions (the SI value is
    factor * value + offset, which must be of one dimension), unless the connection sets
    suppressUnitConversion; an ssc:LinearTransformation (factor, offset) then applies to the value
    in the input's unit (SSP 1.0: in addition to a unit conversion, or instead of it when that is
    suppressed). SystemFileError, naming the connection, for anything else."""
    a, ac, b, bc = link
    ua, ub = units.get((a, ac)), units.get((b, bc))
    where = (f"{path}: the connection {_shown(a)}.{_shown(ac)}{f' ({_shown(ua)})' if ua else ''} -> "
             f"{_shown(b)}.{_shown(bc)}{f' ({_shown(ub)})' if ub else ''}")
    raw = element.get("suppressUnitConversion", "false")
    if raw.strip() not in ("true", "false", "1", "0"):
        raise SystemFileError(f"{where} has suppressUnitConversion = {raw!r}; allowed: true or false")
    suppress = raw.strip() in ("true", "1")
    transforms = [t for t in element if t.tag.startswith(f"{{{NS['ssc']}}}") and t.tag.endswith("Transformation")]
    if len(transforms) > 1:
        raise SystemFileError(f"{where} has {len(transforms)} transformations; allowed: at most one")
    factor, offset, text = 1.0, 0.0, []
    if ua and ub and ua != ub and not suppress:
        fa, fb = _base_unit(path, ua, definitions), _base_unit(path, ub, definitions)
        undefined = [u for u, d in ((ua, fa), (ub, fb)) if d is None]
        if undefined:
            raise SystemFileError(f"{where} joins connectors of different units, and the package defines no unit "
                                  f"{' and no unit '.join(repr(u) for u in undefined)} to convert between them; "
                                  f"allowed: units that the SSD's ssd:Units defines (ssc:Unit with its ssc:BaseUnit)")
        if fa[0] != fb[0]:
            raise SystemFileError(f"{where} joins connectors of different dimensions ({_shown(ua)} is {_dimension(fa[0])}, "
                                  f"{_shown(ub)} is {_dimension(fb[0])}), which no unit conversion relates; allowed: "
                                  f"connectors whose units have the same SI base units")
        factor, offset = fa[1] / fb[1], (fa[2] - fb[2]) / fb[1]
        text.append(f"{_shown(ua)} to {_shown(ub)}")
    if transforms:
        t = transforms[0]
        kind = t.tag.rpartition("}")[2]
        if kind in MAPPINGS:
            raise SystemFileError(f"{where} has an ssc:{kind}, which maps {MAPPINGS[kind]} values; this master "
                                  f"connects Real connectors only; allowed on a connection: ssc:LinearTransformation")
        if kind != "LinearTransformation":
            raise SystemFileError(f"{where} has an ssc:{kind}, which SSP 1.0 does not define; allowed: "
                                  f"ssc:LinearTransformation")
        wrong = sorted({types.get(e) for e in ((a, ac), (b, bc))} - {None, "Real"})
        if wrong:
            raise SystemFileError(f"{where} has an ssc:LinearTransformation between connectors of type "
                                  f"{', '.join(wrong)}; allowed: a linear transformation between Real connectors")
        values = []
        for what, default in (("factor", "1"), ("offset", "0")):
            raw = t.get(what, default)
            try:
                value = float(raw) if "_" not in raw else math.nan
            except ValueError:
                value = math.nan
            if not math.isfinite(value):
                raise SystemFileError(f"{where} has an ssc:LinearTransformation {what} = {raw!r}; allowed: a finite "
                                      f"number")
            values.append(value)
        factor, offset = values[0] * factor, values[0] * offset + values[1]
        text.append(f"ssc:LinearTransformation factor {values[0]!r} offset {values[1]!r}")
    if (factor, offset) == (1.0, 0.0):
        return None
    return Conversion(factor, offset, f"{', then '.join(text)}: value * {factor!r} + {offset!r}")


def _shown(name):
    """A name of the SSD as a message shows it: as it is, or quoted when it is empty, no text or holds a
    character that does not print (a newline would break the message's one line)."""
    return name if isinstance(name, str) and name and name.isprintable() else repr(name)


def _seconds(path, what, raw, positive=False):
    """The time ``raw`` (text of an SSD attribute), in s; SystemFileError naming it when it is not a
    finite number (or, ``positive``, not more than 0)."""
    try:
        value = float(raw)
    except (TypeError, ValueError):
        value = None
    if value is None or not math.isfinite(value) or (positive and value <= 0) or "_" in str(raw):
        allowed = "a finite number of seconds" + (", more than 0" if positive else "")
        raise SystemFileError(f"{path}: {what} = {raw!r} is not allowed; allowed: {allowed}")
    return value


def _inside(source):
    """True for a relative path that stays inside the package (no root, no drive, no '..')."""
    if not source or "\\" in source:
        return False
    parts = source.split("/")
    return not source.startswith("/") and ":" not in parts[0] and ".." not in parts and "" not in parts


# ---------------------------------------------------------------- command line
def _parse_starts(src, items):
    """``["PositionController.position_command=0.02", ...]`` (display units, deg) -> {component: {input: SI}}."""
    from fmpy import read_model_description

    system = read_ssp(src)
    out = {}
    for item in items or []:
        key, sep, raw = item.partition("=")
        comp, dot, name = key.partition(".")
        if not sep or not dot:
            raise UsageError(f"--start {item!r}: expected COMPONENT.INPUT=VALUE, "
                                  f"e.g. PositionController.position_command=0.02")
        if comp not in system.components:
            raise UsageError(f"--start {item!r}: unknown component {comp!r}; "
                                  f"allowed: {', '.join(system.components)}")
        with zipfile.ZipFile(src) as z, tempfile.TemporaryDirectory() as tmp:
            md = read_model_description(_extract(z, src, system.components[comp], tmp))
        inputs = {v.name: v for v in md.modelVariables if v.causality == "input"}
        if name not in inputs:
            raise UsageError(f"--start {item!r}: {comp} has no input {name!r}; allowed: {', '.join(inputs)}")
        try:
            value = parameters.number(raw)
        except ValueError:
            raise UsageError(f"--start {item!r}: {raw!r} is not a number") from None
        if not math.isfinite(value):
            raise UsageError(f"--start {item!r}: {raw!r} is not finite; an input must be a finite number")
        v = inputs[name]
        out.setdefault(comp, {})[name] = parameters.from_display(value, v.unit or "", v.displayUnit or "")
    return out


def stale_fmus(ssp):
    """The components of the package ``ssp`` whose FMU carries other code than this checkout's."""
    system = read_ssp(ssp)
    stale = []
    with zipfile.ZipFile(ssp) as z:
        for comp, source in system.components.items():
            if comp in MODELS and fmu_sources_digest(_read(z, ssp, source)) != sources_digest(comp):
                stale.append(comp)
    return stale


def warn_if_stale(ssp):
    """A warning on stderr when the package runs other code than the checkout (it still runs: the
    FMUs as packaged are what runs)."""
    stale = stale_fmus(ssp)
    if stale:
        sys.stderr.write(f"testbed: warning: {', '.join(stale)} in {ssp} carry other code than this checkout; "
                         f"the run uses the FMUs as packaged (run 'testbed build' to rebuild them)\n")
    return stale


def check_destination(dest):
    """ExportError naming ``dest`` unless a package file can be written there: not a folder, in a folder
    that exists."""
    dest = Path(dest)
    if dest.is_dir():
        raise ExportError(f"{dest} is a folder; allowed: a package file to write (e.g. {dest / 'testbed.ssp'})")
    folder = dest.parent
    if not folder.is_dir():
        what = "is a file, not a folder" if folder.exists() else "does not exist"
        raise ExportError(f"{dest} cannot be written: its folder {folder} {what}; allowed: a package file in an "
                          f"existing folder")


def main(argv=None):
    ap = argparse.ArgumentParser(prog="python -m antenna_testbed.orchestrator.engine.system",
                                 description="Copy an SSP package of the system with other parameter values.")
    ap.add_argument("src", help="source package, e.g. fmus/testbed.ssp")
    ap.add_argument("dest", help="package to write")
    ap.add_argument("--set", action="append", metavar="COMPONENT.PARAM=VALUE",
                    help="parameter value in the unit 'testbed list' shows (repeatable)")
    ap.add_argument("--start", action="append", metavar="COMPONENT.INPUT=VALUE",
                    help="start value of an FMU input, in its display unit (deg for angles), e.g. "
                         "PositionController.position_command=0.02 for a 0.02 deg step (repeatable)")
    ap.add_argument("--design", action="append", metavar="LQGDesign.NAME=VALUE",
                    help="rebuild the package's LQGRateLoop FMU with this design value, in the unit 'testbed list' "
                         "shows, e.g. LQGDesign.design_wind_speed=1.3 (repeatable; the design is a build-time value)")
    ap.add_argument("--name", help="name of the parameter sets in the copy (default: as in the source)")
    ap.add_argument("--force", action="store_true", help="overwrite DEST if it exists")
    args = ap.parse_args(argv)
    try:
        check_destination(args.dest)
        if Path(args.dest).exists() and not args.force:
            raise SystemFileError(f"{args.dest} already exists; pass --force to overwrite it")
        if Path(args.dest).resolve() == Path(args.src).resolve():
            raise SystemFileError(f"{args.dest} is the source package itself; write the copy elsewhere")
        design = parse_sets(args.design)
        wrong = sorted(set(design) - {"LQGDesign"})
        if wrong:
            raise SystemFileError(f"--design takes LQGDesign values, not {', '.join(wrong)}; allowed: "
                                  + ", ".join(f"LQGDesign.{n}" for n in parameters.table("LQGDesign")))
        out = derive_ssp(args.src, args.dest, parse_sets(args.set), args.name, _parse_starts(args.src, args.start),
                         designs={"LQGRateLoop": design} if design else None)
    except (TestbedError, ParameterError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
