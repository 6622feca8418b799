"""Results in the layout of the FMI cross-check rules, for other tools to compare against.

    testbed crosscheck small-step [--master jacobi] [--set RateLoop.k_rate=0.3] [--out results/crosscheck] [--force]

runs one scenario and writes, under ``--out``:

* ``testbed/`` -- the system run: ``testbed_ref.csv`` (``time`` and one column
  per recorded output, ``Component.variable``), ``testbed_in.csv`` (the system
  input), ``testbed_ref.opt`` and the units sidecar ``testbed_ref.json``;
* ``fmus/2.0/cs/linux64/antenna-testbed-fmi/<version>/<Model>/`` for each of the four
  FMUs, as the cross-check rules lay out an exported FMU: ``<Model>.fmu``,
  ``<Model>_in.csv`` (every input of the FMU, as the run set it),
  ``<Model>_ref.csv`` (its outputs), ``<Model>_ref.opt``, ``<Model>_ref.json`` and
  a ``ReadMe.md``.

The CSV files follow the rules: comma-separated, a header of quoted names, the
first column ``time`` in s, values in SI units (rad, rad/s, N m; the names carry
no units), every communication point, 17 significant digits. Units live in the
``_ref.json`` sidecar: for each column its unit, display unit, the factor to the
display unit (``deg = rad * 57.29...``) and its description, plus the run's
settings and parameter values. ``_ref.opt`` gives StartTime, StopTime, StepSize
(5 ms) and RelTol.

A tool that follows the rules sets the inputs of t_k, steps, and samples the
outputs at t_k+1 before it sets the next inputs; so does fmpy. For an FMU with
direct feedthrough the value it records at t_k+1 is computed from the input of
t_k. Each ``<Model>_ref.csv`` holds exactly those values (the FMU replayed alone
with the run's inputs), so such a tool reproduces it to the last bit; the
system's ``testbed_ref.csv`` holds what the master read at each point.
An FMU whose parameters the run set other than their defaults (``--set``) is
exported rebuilt with those values as its start values (its own GUID), since an
importer that follows the rules sets no parameters; each sidecar and ReadMe.md
lists them.
"""

import json
import math
import shutil
import tempfile
import zipfile
from pathlib import Path

import numpy as np

from antenna_testbed.components.cores.parameters import SAMPLE_TIME
from antenna_testbed.components.fmu.build import build_fmus
from antenna_testbed.orchestrator.engine import options
from antenna_testbed.orchestrator.engine.display import variable_units
from antenna_testbed.orchestrator.engine.errors import ExportError, UsageError
from antenna_testbed.orchestrator.engine.export import VERSION, check_writable
from antenna_testbed.orchestrator.engine.master import DivergenceError, Master
from antenna_testbed.orchestrator.engine.options import guards_for, parse_sets
from antenna_testbed.orchestrator.engine.system import read_ssp
from antenna_testbed.orchestrator.studies import scenarios

TOOL = "antenna-testbed-fmi"
PLATFORM = "linux64"
REL_TOL = 1e-6


class CrossCheckError(ExportError):
    """A cross-check export that cannot be written."""


def _csv(path, columns):
    """Write {name: array} as a cross-check CSV (first column time), with fmpy's own writer."""
    from fmpy.util import write_csv

    write_csv(path, _structured(columns))


def _structured(columns):
    """{name: array} as the structured array fmpy reads and writes (the first column is time)."""
    names = list(columns)
    table = np.zeros(len(columns[names[0]]), dtype=[(n, np.float64) for n in names])
    for n in names:
        table[n] = np.asarray(columns[n], dtype=float)
    return table


def _opt(path, stop_time, step=SAMPLE_TIME):
    Path(path).write_text(f"StartTime,0.0\nStopTime,{stop_time!r}\nStepSize,{step!r}\nRelTol,{REL_TOL!r}\n")


def _meta(md):
    """{variable: {unit, display_unit, factor, description}} from an fmpy ModelDescription."""
    units = {u.name: u for u in md.unitDefinitions}
    out = {}
    for v in md.modelVariables:
        if v.type != "Real":
            continue
        unit, disp, factor, _ = variable_units(units, v)
        out[v.name] = {"unit": unit, "display_unit": disp, "factor": factor, "description": v.description or ""}
    return out


def replay(fmu_path, parameters, inputs, n, step=SAMPLE_TIME, outputs=None):
    """Run one FMU alone as a tool that follows the cross-check rules does.

    ``inputs`` maps input names to n + 1 samples; returns {output: n + 1 samples}:
    the outputs after initialization with the inputs of t_0, then after each step,
    before the next inputs are set.
    """
    from fmpy import read_model_description, simulate_fmu

    md = read_model_description(str(fmu_path))
    outs = outputs or [v.name for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    signals = _structured({"time": np.arange(n + 1) * step, **inputs}) if inputs else None
    res = simulate_fmu(str(fmu_path), stop_time=n * step, step_size=step, output_interval=step, input=signals,
                       output=outs, start_values=dict(parameters or {}), fmi_type="CoSimulation")
    return {o: np.array(res[o][:n + 1]) for o in outs}


def export(ssp, result, scenario_input, values, out_dir, name, parameters, force=False, disconnect=()):
    """Write the cross-check layout for one run; returns the folders written.

    ``result`` is the orchestrator's Result, ``scenario_input`` the input the run drove
    (``position_command`` or ``Component.input``) and ``values`` its samples.
    """
    from fmpy import read_model_description

    system = read_ssp(ssp)
    out = Path(out_dir)
    sysdir = out / "testbed"
    fmu_root = out / "fmus" / "2.0" / "cs" / PLATFORM / TOOL / VERSION
    targets = [sysdir] + [fmu_root / c for c in system.components]
    existing = [str(t) for t in targets if t.exists() and any(t.iterdir())]
    if existing and not force:
        raise CrossCheckError(f"{', '.join(existing)} already exist(s); pass --force to overwrite")
    n = len(result.time) - 1
    stop = float(result.time[-1])
    if scenario_input in {i[0] for i in system.inputs}:
        comp, var = [(b, bc) for nm, _, b, bc in system.inputs if nm == scenario_input][0]
    else:
        comp, var = scenario_input.split(".", 1)
    dropped = {(b, bc) for _, _, b, bc in disconnect}
    conns = [c for c in system.connections if (c[2], c[3]) not in dropped]
    inputs = {c: {} for c in system.components}
    for a, ac, b, bc in conns:
        inputs[b][bc] = np.array(result[f"{a}.{ac}"])
    inputs[comp][var] = np.asarray(values, dtype=float)
    for key, driven in (result.inputs or {}).items():       # other inputs the scenario drove
        if key != scenario_input and "." in key:
            c, v = key.split(".", 1)
            inputs[c][v] = np.asarray(driven, dtype=float)
    settings = dict(result.settings)

    with tempfile.TemporaryDirectory(prefix="testbed_cc_") as tmp:
        with zipfile.ZipFile(ssp) as z:
            fmus = {c: Path(z.extract(src, tmp)) for c, src in system.components.items()}
        mds = {c: read_model_description(str(p)) for c, p in fmus.items()}
        metas = {c: _meta(md) for c, md in mds.items()}
        for t in targets:
            if t.exists():
                shutil.rmtree(t)
            t.mkdir(parents=True)

        # the system
        cols = {"time": result.time}
        units = {"time": {"unit": "s", "display_unit": "s", "factor": 1.0, "description": "Communication point"}}
        for col in result.columns:
            c, v = col.split(".", 1)
            cols[col] = result[col]
            units[col] = metas[c][v]
        _csv(sysdir / "testbed_ref.csv", cols)
        _csv(sysdir / "testbed_in.csv", {"time": result.time, scenario_input: values})
        units[scenario_input] = metas[comp][var]
        _opt(sysdir / "testbed_ref.opt", stop)
        _sidecar(sysdir / "testbed_ref.json", units, settings, name)

        # each FMU alone; one whose parameters differ from its defaults is rebuilt with them as its
        # start values, since an importer that follows the cross-check rules sets no parameters
        for c in system.components:
            d = fmu_root / c
            md = mds[c]
            changed = _changed(md, parameters.get(c, {}))
            if changed:
                build_fmus(d, start_values={c: changed}, models=[c])
            else:
                shutil.copy(fmus[c], d / f"{c}.fmu")
            all_inputs = [v.name for v in md.modelVariables if v.causality == "input"]
            u = {i: inputs[c].get(i, np.zeros(n + 1)) for i in all_inputs}
            ref = replay(d / f"{c}.fmu", {}, u, n)
            _csv(d / f"{c}_in.csv", {"time": result.time, **u})
            _csv(d / f"{c}_ref.csv", {"time": result.time, **ref})
            _opt(d / f"{c}_ref.opt", stop)
            cunits = {"time": units["time"], **{k: metas[c][k] for k in list(u) + list(ref)}}
            _sidecar(d / f"{c}_ref.json", cunits, {**settings, "start_values": changed}, name)
            _readme(d / "ReadMe.md", c, name, changed, settings)
    return targets


def _changed(md, values):
    """The values that differ from the FMU's own start values."""
    start = {v.name: v.start for v in md.modelVariables}
    out = {}
    for k, v in values.items():
        s = start.get(k)
        try:
            same = s is not None and float(s) == float(v)
        except (TypeError, ValueError):
            same = str(s).lower() == str(v).lower()
        if not same:
            out[k] = v
    return out


def _sidecar(path, units, settings, name):
    body = {"scenario": name, "units": units, "settings": settings,
            "note": "CSV values are in the unit given here; multiply by factor for display_unit"}
    Path(path).write_text(json.dumps(body, indent=2, default=str) + "\n")


def _readme(path, model, name, changed, settings):
    lines = [f"# {model}.fmu: {name}", "",
             f"Exported by the antenna test-bed servo project {VERSION} (pythonfmu 0.7 FMU, FMI 2.0 co-simulation).",
             "", f"`{model}_in.csv` holds the FMU's inputs as the {settings.get('master', '')} master set them in the "
             f"system run `{name}`; `{model}_ref.csv` the outputs an importer that follows the cross-check rules "
             "records for those inputs (outputs sampled after each step, before the next inputs are set).",
             "The step size is 5 ms (the FMU takes any step; its controllers sample every 5 ms).", ""]
    if changed:
        lines += ["This FMU was built with start values that differ from the parameter table's (SI units); an "
                  "importer needs to set none of them:", ""]
        lines += [f"- `{k}` = {v!r}" for k, v in changed.items()]
    else:
        lines.append("All parameters at the FMU's defaults.")
    Path(path).write_text("\n".join(lines) + "\n")


# ------------------------------------------------------------------ command line
def cmd_crosscheck(args):
    scenario = scenarios.get(args.scenario)
    params = {c: dict(v) for c, v in scenario.params.items()}
    for comp, values in parse_sets(args.set).items():
        params.setdefault(comp, {}).update(values)
    stop = scenario.stop_time if args.stop_time is None else args.stop_time
    if not (math.isfinite(stop) and stop > 0):
        raise UsageError(f"--stop-time {stop!r} must be a positive number of seconds")
    ssp = Path(args.fmus) / "testbed.ssp"

    scenario, params = scenarios.bind(scenario, read_ssp(ssp).components, params)

    check_writable(args.out, [], True)      # a folder that can be written, before the run
    t, u = scenario.samples(stop)
    try:
        with Master(ssp, params, algorithm=args.master, disconnect=scenario.disconnect,
                    guards=guards_for(params)) as m:
            result = m.run(stop, {**scenario.inputs(), scenario.input: u})
            full = m.parameters
    except DivergenceError as err:
        raise UsageError(str(err)) from None
    try:
        dirs = export(ssp, result, scenario.input, u, args.out, scenario.name, full, force=args.force,
                      disconnect=scenario.disconnect)
    except CrossCheckError as err:
        raise UsageError(str(err)) from None
    for d in dirs:
        print(f"wrote {d}")
    return 0


def add_parser(subparsers):
    p = subparsers.add_parser("crosscheck", help="run a scenario and write it in the FMI cross-check layout")
    p.add_argument("scenario", help="small-step, large-step, rate-offset-5 or rate-offset-100")
    p.add_argument("--stop-time", type=options.seconds, default=None, help="seconds (default: the scenario's)")
    p.add_argument("--set", action="append", metavar="COMPONENT.PARAM=VALUE",
                   help="override a parameter, in the unit 'testbed list' shows (repeatable)")
    p.add_argument("--master", choices=("gauss-seidel", "jacobi"), default="gauss-seidel")
    p.add_argument("--out", default="results/crosscheck", help="output folder (default: results/crosscheck)")
    p.add_argument("--force", action="store_true", help="overwrite existing folders")
    p.set_defaults(execute=cmd_crosscheck)
