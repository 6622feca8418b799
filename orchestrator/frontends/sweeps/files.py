"""A sweep's files: ``<name>.csv`` (and ``.parquet``), its sidecar ``<name>.json``, and with
``--series`` each run's record in ``<name>/run-0007.csv`` (``.json``)."""

import json
import math

import numpy as np

from antenna_testbed.components.cores import parameters
from antenna_testbed.orchestrator.engine import export
from antenna_testbed.orchestrator.frontends.sweeps.journal import json_default
from antenna_testbed.orchestrator.frontends.sweeps.spec import METRICS

METRIC_DEFINITIONS = {
    "settling_time_s": "time after which the antenna position stays within 2 % of the step (s); inf if it "
                       "is outside at the end of the run (the note says why)",
    "overshoot": "fraction of the step beyond the target",
    "peak_rate_deg_s": "largest |antenna rate| (deg/s)",
    "peak_acceleration_deg_s2": "largest |backward difference of the sampled antenna rate| (deg/s2)",
    "steady_state_error_deg": "mean of command - antenna position over the end window (deg)",
    "steady_state_error_max_deg": "largest |command - antenna position| over the end window (deg)",
    "bandwidth_hz": "-3 dB bandwidth of the frequency response (Hz)",
}
COLUMN_DEFINITIONS = {
    "run": "the run's index in the sweep (0, 1, ...)",
    "status": "ok, or failed (the run raised: its error is in the error column)",
    "note": "why a metric has no finite value (e.g. a settling time of inf)",
    "error": "why a failed run failed",
    "elapsed_s": "wall time of the run in its process (s)",
    "worker": "host:process that ran it",
}


def columns(sweep):
    return ["run", "status", *sweep.columns(), *METRICS, "note", "error", "elapsed_s", "worker"]


def rows(sweep, results):
    out = []
    for r in results:
        row = {"run": r["index"], "status": r["status"]}
        row.update(sweep.runs[r["index"]])
        row.update({m: (r.get("metrics") or {}).get(m, math.nan) for m in METRICS})
        row["note"] = r.get("note", "")
        row["error"] = r.get("error", "")
        row["elapsed_s"] = r.get("elapsed_s", math.nan)
        row["worker"] = r.get("worker", "")
        out.append(row)
    return out


def frame(sweep, results):
    import pandas as pd

    return pd.DataFrame(rows(sweep, results), columns=columns(sweep))


def _cell(value):
    """A CSV cell as pandas writes it with float_format "%.10g" (NaN and None empty)."""
    if value is None or isinstance(value, float) and math.isnan(value):
        return ""
    if isinstance(value, float):
        return "%.10g" % value
    return str(value)


def write_csv(path, sweep, results):
    import csv

    with open(path, "w", newline="", encoding="utf-8") as f:
        writer = csv.writer(f, lineterminator="\n")
        cols = columns(sweep)
        writer.writerow(cols)
        for row in rows(sweep, results):
            writer.writerow([_cell(row[c]) for c in cols])


def meta(sweep, results, complete):
    units = {}
    for k in sweep.columns():
        comp, name = k.split(".")
        p = parameters.table(comp)[name]
        units[k] = p.display_unit or p.unit
    out = {
        "scenario": sweep.plan["scenario"], "master": sweep.plan["master"], "spec_hash": sweep.hash,
        "runs": len(sweep.runs), "done": len(results), "complete": complete,
        "failed": sum(r["status"] != "ok" for r in results),
        "missing": sweep.missing, "missing_reason": sweep.reason,
        "fixed_parameters": export.display_parameters(sweep.fixed), "parameter_units": units,
        "metrics": METRIC_DEFINITIONS, "columns": COLUMN_DEFINITIONS,
        "spec": dict(sweep.spec),
    }
    if sweep.plan["kind"] == "frequency":
        out["frequencies_hz"] = sweep.plan["freqs"]
    return out


def write_table(sweep, results, complete=True):
    """The table of ``results`` (one per run done, by index) and its sidecar; returns the CSV's path."""
    csv_path = sweep.out / f"{sweep.name}.csv"
    export._atomic_write(csv_path, lambda p: write_csv(p, sweep, results))
    if sweep.parquet:
        table = frame(sweep, results)
        export._atomic_write(sweep.out / f"{sweep.name}.parquet", lambda p: table.to_parquet(p, index=False))
    text = json.dumps(meta(sweep, results, complete), indent=2, default=json_default) + "\n"
    export._atomic_write(sweep.out / f"{sweep.name}.json", lambda p: p.write_text(text))
    return csv_path


def write_series(sweep, index, series):
    """One run's record (a time response) or gains per frequency (a frequency response)."""
    folder = sweep.out / sweep.name
    folder.mkdir(parents=True, exist_ok=True)
    stem = f"run-{index:04d}"
    plan = sweep.plan
    if series[0] == "time":
        _, result, inputs = series
        columns = {col: (inputs[key], unit, disp, factor, desc)
                   for key, (col, unit, disp, factor, desc) in plan["columns"].items()}
        export.write_result(result, folder, stem, force=True,
                            extra={"scenario": plan["scenario"], "sweep": sweep.name, "run": index,
                                   "values": sweep.runs[index]}, inputs=columns)
    else:
        import pandas as pd

        _, freqs, gains = series
        table = pd.DataFrame({"frequency_hz": freqs, "gain_db": 20 * np.log10(np.abs(gains)),
                              "phase_deg": np.degrees(np.angle(gains))})
        export._atomic_write(folder / f"{stem}.csv", lambda p: table.to_csv(p, index=False, float_format="%.10g"))
