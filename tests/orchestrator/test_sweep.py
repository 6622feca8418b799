"""testbed sweep: specs checked up front, failures kept as rows, the journal and resume, the files,
the package kept privately. Dask: tests/orchestrator/test_sweep_dask.py; bad inputs:
tests/orchestrator/test_sweep_inputs.py."""

import json
import math
import os
import re
import stat

import numpy as np
import pandas as pd
import pytest

from antenna_testbed.orchestrator.frontends.cli import main
from antenna_testbed.orchestrator.engine.errors import InputFileError, UsageError
from antenna_testbed.orchestrator.frontends.sweeps import METRICS, Sweep, SweepInterrupted, build, worker
from antenna_testbed.orchestrator.frontends.sweeps.cluster import batches
from antenna_testbed.orchestrator.frontends.sweeps.spec import grid_option, random_option

# two short step runs that settle and one Jacobi run that diverges (k_rate = 1.2, docs/COUPLING.md)
JACOBI = {"name": "jacobi", "scenario": "small-step", "stop_time": 1.0, "master": "jacobi",
          "grid": {"RateLoop.k_rate": [0.3, 1.2, 0.25]}}
STEPS = {"name": "steps", "scenario": "small-step", "stop_time": 1.5,
         "set": {"Plant.encoder_resolution": 0.0},
         "grid": {"PositionController.k_p": [4.0, 8.0], "RateLoop.k_rate": [1.0, 1.2]}}


def metrics(results):
    return [(r["index"], r["status"], tuple(r["metrics"][m] for m in METRICS)) for r in results]


def same(a, b):
    """Equal metrics, NaN equal to NaN (metrics a scenario does not define)."""
    assert [x[:2] for x in a] == [x[:2] for x in b]
    for x, y in zip(a, b):
        np.testing.assert_array_equal(np.array(x[2], float), np.array(y[2], float))


def sweep_cli(fmus_dir, *argv):
    return main(["--fmus", str(fmus_dir), "sweep", *map(str, argv)])


# ------------------------------------------------------------------ the specification
def test_a_grid_is_every_combination_and_values_are_checked_before_running():
    plan, runs, fixed = build(STEPS)
    assert runs == [{"PositionController.k_p": kp, "RateLoop.k_rate": kr} for kp in (4.0, 8.0) for kr in (1.0, 1.2)]
    assert fixed == {"Plant": {"encoder_resolution": 0.0}}
    assert plan["kind"] == "time" and plan["stop"] == pytest.approx(1.5) and len(plan["samples"]) == 301
    with pytest.raises(InputFileError, match="RateLoop.k_rate = 500 1 is out of range; allowed: 0 to 100"):
        build(dict(STEPS, grid={"RateLoop.k_rate": [1.0, 500.0]}))
    with pytest.raises(InputFileError, match="unknown parameter 'k_pp' of RateLoop"):
        build(dict(STEPS, grid={"RateLoop.k_pp": [1.0]}))
    with pytest.raises(InputFileError, match="both a grid and a random sample"):
        build(dict(STEPS, random={"samples": 3, "parameters": {"RateLoop.k_rate": {"min": 1, "max": 2}}}))
    with pytest.raises(InputFileError, match="scenario = 'medium-step' is not allowed; allowed: small-step"):
        build(dict(STEPS, scenario="medium-step"))


def test_values_are_kept_in_the_unit_testbed_list_shows_and_typed():
    plan, runs, fixed = build({"scenario": "small-step", "set": {"Plant.backlash": 0.02},
                               "grid": {"Backlash.mode": [1, 2.0], "PositionController.cpp_enabled": [True, False]}})
    assert runs[1] == {"Backlash.mode": 1, "PositionController.cpp_enabled": False}
    assert type(runs[2]["Backlash.mode"]) is int
    assert fixed["Plant"]["backlash"] == pytest.approx(np.radians(0.02))     # SI inside, degrees outside


@pytest.mark.parametrize("item, key, values", [
    ("RateLoop.k_rate=0.6,0.9,1.2", "RateLoop.k_rate", [0.6, 0.9, 1.2]),
    ("RateLoop.k_rate = 0.6, 0.9", "RateLoop.k_rate", [0.6, 0.9]),
    ("PositionController.k_p=4:12:5", "PositionController.k_p", [4.0, 6.0, 8.0, 10.0, 12.0]),
    ("PositionController.k_p=12:4:3", "PositionController.k_p", [12.0, 8.0, 4.0]),
    ("PositionController.k_p=5:5:1", "PositionController.k_p", [5.0]),
    ("Backlash.mode=1,2", "Backlash.mode", [1, 2]),
    ("PositionController.cpp_enabled=true,0", "PositionController.cpp_enabled", [True, False]),
    ("Plant.backlash=0.01,1e-2", "Plant.backlash", [0.01, 0.01]),
])
def test_grid_options_parse(item, key, values):
    got_key, got = grid_option(item)
    assert got_key == key and got == pytest.approx(values) and [type(v) for v in got] == [type(v) for v in values]


@pytest.mark.parametrize("item, key, axis", [
    ("RateLoop.k_rate=0.8:1.2", "RateLoop.k_rate", {"min": 0.8, "max": 1.2, "log": False}),
    ("RateLoop.k_rp=1:2:log", "RateLoop.k_rp", {"min": 1.0, "max": 2.0, "log": True}),
    ("Backlash.mode=1,2", "Backlash.mode", {"values": [1, 2]}),
    ("PositionController.tau_ff=0.005,0.011,0.02", "PositionController.tau_ff", {"values": [0.005, 0.011, 0.02]}),
])
def test_random_options_parse(item, key, axis):
    assert random_option(item) == (key, axis)


@pytest.mark.parametrize("parse, item, fragment", [
    (grid_option, "RateLoop.k_rate=1:2:0", "num = 0 is not allowed"),
    (grid_option, "RateLoop.k_rate=a,b", "'a' is not a number"),
    (grid_option, "X=1", "'X' is not COMPONENT.PARAM"),
    (random_option, "RateLoop.k_rate=1", None),          # a choice of one value is allowed
    (random_option, "RateLoop.k_rate=3:1", "min 3 > max 1"),
])
def test_option_errors_are_usage_errors_naming_the_option(parse, item, fragment):
    if fragment is None:
        assert parse(item)[1] == {"values": [1.0]}
        return
    with pytest.raises(UsageError) as err:
        parse(item)
    assert str(err.value).startswith(f"{'--grid' if parse is grid_option else '--random'} {item!r}: ")
    assert fragment in str(err.value)


def test_a_stop_time_is_a_whole_number_of_steps_in_a_spec_and_an_option(fmus_dir, tmp_path, capsys):
    spec = {"scenario": "small-step", "grid": {"RateLoop.k_rate": [1.0]}}
    for stop in (0.0123, 0.0051, 1.0000001):
        with pytest.raises(InputFileError, match=rf"stop_time = {stop!r} s must be a positive whole multiple of the "
                                                 r"0.005 s step; allowed: 0.005 to 86400 s"):
            build(dict(spec, stop_time=stop))
    for stop, samples in ((0.1, 21), (0.3, 61), (1, 201), (2.345, 470)):       # 0.1 / 0.005 is 20.000000000000004
        plan, _, _ = build(dict(spec, stop_time=stop))
        assert len(plan["samples"]) == samples and plan["stop"] == pytest.approx(stop)
    code = sweep_cli(fmus_dir, "--scenario", "small-step", "--grid", "RateLoop.k_rate=1", "--stop-time", "0.0123",
                     "--out", tmp_path, "--serial")
    assert code == 2
    assert "--stop-time 0.0123 s must be a positive whole multiple of the 0.005 s step" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())


def test_an_empty_scheduler_address_is_refused_not_a_local_cluster(fmus_dir, tmp_path, capsys):
    for address in ("", "  "):
        code = sweep_cli(fmus_dir, "--scenario", "small-step", "--grid", "RateLoop.k_rate=1", "--stop-time", "0.1",
                         "--out", tmp_path, "--scheduler", address)
        assert code == 2
        assert f"--scheduler {address!r} is not a Dask scheduler address" in capsys.readouterr().err
    code = sweep_cli(fmus_dir, "--scenario", "small-step", "--grid", "RateLoop.k_rate=1", "--out", tmp_path,
                     "--scheduler", "", "--serial")
    assert code == 2 and "--serial and --scheduler exclude each other" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())


def test_a_random_sample_is_reproducible_from_its_seed():
    spec = {"scenario": "small-step", "random": {"samples": 50, "seed": 7, "parameters": {
        "PositionController.tau_ff": {"min": 0.005, "max": 0.02},
        "RateLoop.k_rp": {"min": 1.0, "max": 2.0, "log": True}, "Backlash.mode": {"values": [1, 2]}}}}
    _, a, _ = build(spec)
    _, b, _ = build(spec)
    assert a == b and len(a) == 50
    assert all(0.005 <= r["PositionController.tau_ff"] <= 0.02 and 1.0 <= r["RateLoop.k_rp"] <= 2.0 for r in a)
    assert {r["Backlash.mode"] for r in a} == {1, 2}
    # log-uniform: about half of the draws below the geometric mean sqrt(2), not the arithmetic 1.5
    assert 15 <= sum(r["RateLoop.k_rp"] < math.sqrt(2) for r in a) <= 35
    assert sum(r["RateLoop.k_rp"] < 1.5 for r in a) > sum(r["RateLoop.k_rp"] < math.sqrt(2) for r in a)
    _, c, _ = build({**spec, "random": {**spec["random"], "seed": 8}})
    assert c != a


@pytest.mark.parametrize("runs, slots", [(160, 2), (40, 2), (7, 4), (1, 1), (1000, 8)])
def test_batches_cover_every_run_once_and_shrink(runs, slots):
    got = batches(range(runs), slots)
    assert [i for b in got for i in b] == list(range(runs))
    sizes = [len(b) for b in got]
    assert sizes == sorted(sizes, reverse=True) and sizes[-1] == 1 and max(sizes) <= 32
    assert len(got) <= runs and (runs < 8 * slots or len(got) < runs / 2)   # far fewer tasks than runs
    assert len(got) >= min(runs, 4 * slots)                                 # enough to spread


# ------------------------------------------------------------------ serial: failures, files, resume
def test_a_run_that_raises_is_a_row_with_its_error_and_the_exit_status_says_so(fmus_dir, tmp_path, capsys):
    spec = tmp_path / "jacobi.toml"
    spec.write_text('name = "jacobi"\nscenario = "small-step"\nstop_time = 1.0\nmaster = "jacobi"\n'
                    '[grid]\n"RateLoop.k_rate" = [0.3, 1.2, 0.25]\n')
    code = sweep_cli(fmus_dir, spec, "--serial", "--out", tmp_path, "--quiet")
    captured = capsys.readouterr()
    assert code == 1
    table = pd.read_csv(tmp_path / "jacobi.csv")
    assert list(table.status) == ["ok", "failed", "ok"]
    bad = table.iloc[1]
    assert bad["RateLoop.k_rate"] == 1.2 and bad["error"].startswith("DivergenceError: jacobi run diverged")
    assert np.isnan(bad["peak_rate_deg_s"]) and table.peak_rate_deg_s[[0, 2]].notna().all()
    assert table.error[[0, 2]].isna().all()
    assert "run 1 failed (RateLoop.k_rate=1.2): DivergenceError: jacobi run diverged" in captured.err
    assert captured.out.startswith("3 runs in ") and "; 1 of 3 failed; wrote" in captured.out
    meta = json.loads((tmp_path / "jacobi.json").read_text())
    assert meta["complete"] and meta["failed"] == 1 and meta["runs"] == 3 and meta["missing"] == []
    assert not (tmp_path / "jacobi.journal.jsonl").exists()         # every run has a result
    # results are not overwritten silently, and a finished sweep has nothing to resume
    before = (tmp_path / "jacobi.csv").read_bytes()
    assert sweep_cli(fmus_dir, spec, "--serial", "--out", tmp_path, "--quiet") == 2
    assert "already exist" in capsys.readouterr().err
    assert sweep_cli(fmus_dir, spec, "--serial", "--out", tmp_path, "--quiet", "--resume") == 2
    assert "nothing to resume" in capsys.readouterr().err
    assert (tmp_path / "jacobi.csv").read_bytes() == before
    assert sweep_cli(fmus_dir, spec, "--serial", "--out", tmp_path, "--quiet", "--force") == 1


def test_a_sweep_of_valid_runs_exits_0(fmus_dir, tmp_path, capsys):
    code = sweep_cli(fmus_dir, "--scenario", "small-step", "--stop-time", "0.5", "--grid", "RateLoop.k_rate=1,1.1",
                     "--serial", "--out", tmp_path, "--quiet")
    assert code == 0, capsys.readouterr().err
    assert capsys.readouterr().out.startswith("2 runs in ")


def test_an_interrupted_sweep_keeps_its_runs_and_resumes_exactly_the_rest(fmus_dir, tmp_path, capsys):
    fresh = Sweep(STEPS, fmus=fmus_dir, out=tmp_path / "fresh").run("serial")

    sweep = Sweep(STEPS, fmus=fmus_dir, out=tmp_path)
    with pytest.raises(SweepInterrupted, match="2 of 4 runs done"):
        sweep.run("serial", progress=stop_after(2))
    assert len(pd.read_csv(tmp_path / "steps.csv")) == 2          # the runs done are in the table
    meta = json.loads((tmp_path / "steps.json").read_text())
    assert not meta["complete"] and meta["missing"] == [2, 3]
    with pytest.raises(Exception, match="unfinished sweep; allowed: --resume to finish it, or --force"):
        Sweep(STEPS, fmus=fmus_dir, out=tmp_path).run("serial")      # no silent restart
    # a line cut short by the interruption: that run is run again
    journal = tmp_path / "steps.journal.jsonl"
    lines = journal.read_text().splitlines(keepends=True)
    journal.write_text("".join(lines[:-1]) + lines[-1][:40])
    # and a record whose metrics are no mapping (edited by hand, another tool's): run again too
    rec = json.loads(lines[1])
    journal.write_text(lines[0] + json.dumps(dict(rec, metrics=[1, 2])) + "\n" + "".join(lines[2:-1])
                       + lines[-1][:40])
    ran = []
    resumed = Sweep(STEPS, fmus=fmus_dir, out=tmp_path)
    results = resumed.run("serial", resume=True, progress=lambda done, total, failed: ran.append((done, total)))
    assert ran == [(1, 4), (2, 4), (3, 4), (4, 4)] and resumed.ran == 4 and resumed.from_journal == 0
    same(metrics(results), metrics(fresh))
    assert json.loads((tmp_path / "steps.json").read_text())["complete"] and not journal.exists()


def stop_after(n):
    def progress(done, total, failed):
        if done == n:
            raise KeyboardInterrupt
    return progress


def build_spec(args):
    from antenna_testbed.orchestrator.frontends.cli import build_parser
    from antenna_testbed.orchestrator.frontends.sweeps.spec import spec_from_args

    return spec_from_args(build_parser().parse_args(["sweep", *map(str, args)]))[0]


def test_a_resumed_sweep_counts_what_it_ran(fmus_dir, tmp_path, capsys):
    args = ["--scenario", "small-step", "--stop-time", "0.5", "--grid", "RateLoop.k_rate=1,1.05,1.1,1.15",
            "--serial", "--out", tmp_path, "--quiet"]
    with pytest.raises(SweepInterrupted):
        Sweep(build_spec(args), fmus=fmus_dir, out=tmp_path).run("serial", progress=stop_after(3))
    assert sweep_cli(fmus_dir, *args, "--resume") == 0
    out = capsys.readouterr().out
    assert re.match(r"1 run \(3 from the journal\) in \d+\.\d s; wrote ", out), out


def test_runs_left_undone_keep_the_journal_and_resume_runs_them(fmus_dir, tmp_path, monkeypatch, capsys):
    """Runs whose tasks did not come back are no rows: the journal stays, the exit status is 1, and
    --resume runs exactly those."""
    args = ["--scenario", "small-step", "--stop-time", "0.5", "--grid", "RateLoop.k_rate=1,1.05,1.1,1.15",
            "--serial", "--out", tmp_path, "--quiet"]
    original = Sweep._serial

    def half(self, name, todo, record):
        original(self, name, todo[::2], record)
        return "its task did not come back in 3 attempts (FutureCancelledError)"

    monkeypatch.setattr(Sweep, "_serial", half)
    assert sweep_cli(fmus_dir, *args) == 1
    out = capsys.readouterr().out
    assert "2 runs in" in out and "2 not run (its task did not come back" in out and "kept for --resume" in out
    assert pd.read_csv(tmp_path / "sweep-small-step.csv").run.tolist() == [0, 2]
    assert (tmp_path / "sweep-small-step.journal.jsonl").exists()
    monkeypatch.setattr(Sweep, "_serial", original)
    ran, run_one = [], worker.run_one

    def counted(package, plan, index, params, series=False):
        ran.append(index)
        return run_one(package, plan, index, params, series)

    monkeypatch.setattr(worker, "run_one", counted)
    assert sweep_cli(fmus_dir, *args, "--resume") == 0
    assert ran == [1, 3]
    assert pd.read_csv(tmp_path / "sweep-small-step.csv").run.tolist() == [0, 1, 2, 3]
    assert not (tmp_path / "sweep-small-step.journal.jsonl").exists()


def test_progress_on_a_log_is_a_line_per_tenth_with_the_time_left(fmus_dir, tmp_path, capsys):
    code = sweep_cli(fmus_dir, "--scenario", "small-step", "--stop-time", "0.1", "--grid",
                     "RateLoop.k_rate=0.5:1.5:30", "--serial", "--out", tmp_path)
    err = capsys.readouterr().err.splitlines()
    assert code == 0
    lines = [line for line in err if line.startswith("sweep")]
    assert 10 <= len(lines) <= 11
    assert all("left" in line for line in lines[1:-1]) and "(30 of 30 runs), took" in lines[-1]


def test_series_and_parquet_on_request(fmus_dir, tmp_path):
    spec = dict(STEPS, grid={"PositionController.k_p": [8.0]})
    Sweep(spec, fmus=fmus_dir, out=tmp_path, parquet=True, series=True).run("serial")
    series = pd.read_csv(tmp_path / "steps" / "run-0000.csv")
    assert series["Plant.antenna_position"].iloc[-1] == pytest.approx(0.02, abs=0.002)
    assert len(series) == 301
    table, parquet = pd.read_csv(tmp_path / "steps.csv"), pd.read_parquet(tmp_path / "steps.parquet")
    assert list(parquet.columns) == list(table.columns) and len(parquet) == len(table) == 1
    assert parquet.settling_time_s[0] == pytest.approx(table.settling_time_s[0], rel=1e-9)


def test_a_settling_time_of_inf_says_why(fmus_dir, tmp_path):
    """The 0.0025 deg encoder keeps a 0.02 deg step outside its 2 % band (0.0004 deg); the ideal one does not."""
    spec = {"name": "enc", "scenario": "small-step", "grid": {"Plant.encoder_resolution": [0.0025, 0.0]}}
    quantized, ideal = Sweep(spec, fmus=fmus_dir, out=tmp_path).run("serial")
    assert math.isinf(quantized["metrics"]["settling_time_s"])
    assert "encoder's 0.0025 deg quantization is wider than the 2 % band" in quantized["note"]
    assert math.isfinite(ideal["metrics"]["settling_time_s"]) and ideal["note"] == ""
    table = pd.read_csv(tmp_path / "enc.csv")
    assert "quantization" in table.note[0] and pd.isna(table.note[1])


def test_a_scenarios_own_values_and_inputs_reach_its_runs(fmus_dir, tmp_path):
    """large-step-no-cpp turns the CPP off (unless the sweep sets it), disturbance-step drives a torque too."""
    grid = {"RateLoop.k_rate": [1.2]}
    (no_cpp,) = Sweep({"scenario": "large-step-no-cpp", "stop_time": 4.0, "grid": grid}, fmus=fmus_dir,
                      out=tmp_path).run("serial")
    (set_off,) = Sweep({"scenario": "large-step", "stop_time": 4.0, "grid": grid, "name": "off",
                        "set": {"PositionController.cpp_enabled": False}}, fmus=fmus_dir, out=tmp_path).run("serial")
    (cpp,) = Sweep({"scenario": "large-step", "stop_time": 4.0, "grid": grid}, fmus=fmus_dir,
                   out=tmp_path).run("serial")
    same(metrics([no_cpp]), metrics([set_off]))
    assert no_cpp["metrics"]["peak_acceleration_deg_s2"] != cpp["metrics"]["peak_acceleration_deg_s2"]
    (back_on,) = Sweep({"scenario": "large-step-no-cpp", "stop_time": 4.0, "grid": grid, "name": "on",
                        "set": {"PositionController.cpp_enabled": True}}, fmus=fmus_dir, out=tmp_path).run("serial")
    same(metrics([back_on]), metrics([cpp]))
    Sweep({"scenario": "disturbance-step", "stop_time": 2.0, "grid": grid}, fmus=fmus_dir, out=tmp_path,
          series=True).run("serial")
    series = pd.read_csv(tmp_path / "sweep-disturbance-step" / "run-0000.csv")
    assert series["Plant.disturbance_torque"].iloc[0] == 0 and series["Plant.disturbance_torque"].iloc[-1] == 120


def test_a_frequency_response_sweep_gives_the_bandwidth(fmus_dir, tmp_path):
    spec = {"name": "bw", "scenario": "frequency-response", "set": {"Plant.encoder_resolution": 0.0},
            "grid": {"PositionController.tau_ff": [0.011]},
            "frequency_response": {"loop": "position", "frequencies_hz": [4, 12, 16, 20, 30],
                                   "amplitude": 1e-6, "discard": 2.0, "periods": 4}}
    (res,) = Sweep(spec, fmus=fmus_dir, out=tmp_path).run("serial")
    assert res["status"] == "ok", res["error"]
    assert 10.0 < res["metrics"]["bandwidth_hz"] < 30.0
    assert np.isnan(res["metrics"]["settling_time_s"])


@pytest.mark.slow
def test_the_help_examples_frequency_response_gives_the_figure_it_claims(fmus_dir, tmp_path, capsys):
    from antenna_testbed.orchestrator.frontends import sweep as command

    text = command.__doc__
    example = text[text.index("testbed sweep --scenario frequency-response"):]
    example, claim = example.split("# bandwidth_hz:", 1)
    argv = example.replace("\\\n", " ").split()[2:]
    figures = dict((tau, float(value)) for value, tau in re.findall(r"([\d.]+) (?:Hz )?for (?:tau_ff = )?([\d.]+)",
                                                                   claim.splitlines()[0]))
    assert sweep_cli(fmus_dir, *argv, "--serial", "--out", tmp_path, "--quiet") == 0
    table = pd.read_csv(tmp_path / "sweep-frequency-response-position.csv")
    got = dict(zip(table["PositionController.tau_ff"].map(lambda v: f"{v:g}"), table.bandwidth_hz))
    assert set(figures) == set(got) == {"0.008", "0.011", "0.014"}
    for tau, figure in figures.items():       # within 0.5 % (the encoder on would be 7 % lower)
        assert got[tau] == pytest.approx(figure, rel=0.005), (tau, got[tau])
    assert "(the report's figure)" in claim.splitlines()[0]


# ------------------------------------------------------------------ the package, kept privately
def test_the_package_copy_is_private_and_checked_before_each_load(ssp, tmp_path):
    data = ssp.read_bytes()
    package = worker.PrivatePackage(worker.digest(data), data)
    try:
        assert stat.S_IMODE(os.stat(package.dir).st_mode) == 0o700
        assert stat.S_IMODE(os.stat(package.path).st_mode) == 0o600
        assert package.verify() == package.path
        os.chmod(package.path, 0o644)
        with pytest.raises(worker.PackageError, match="no longer private"):
            package.verify()
        os.chmod(package.path, 0o600)
        with open(package.path, "r+b") as f:
            f.seek(100)
            f.write(bytes([data[100] ^ 0xFF]))           # a byte that differs from the one there
        with pytest.raises(worker.PackageError, match="was changed"):
            package.verify()
    finally:
        package.remove()
    with pytest.raises(worker.PackageError, match="not the"):
        worker.PrivatePackage("0" * 64, data)


def test_a_package_planted_in_the_temporary_folder_is_never_run(fmus_dir, ssp, tmp_path, monkeypatch):
    """A file at the names a sweep used to reuse without a check is neither read nor changed."""
    import tempfile

    shared = tmp_path / "shared-tmp"
    shared.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(shared))
    digest = worker.digest(ssp.read_bytes())
    planted = [shared / f"testbed-sweep-{digest[:16]}.ssp", shared / f"testbed-sweep-{digest[:16]}"]
    planted[0].write_bytes(b"PK not a package")
    (results,) = Sweep(dict(STEPS, grid={"RateLoop.k_rate": [1.0]}), fmus=fmus_dir, out=tmp_path / "out").run("serial")
    assert results["status"] == "ok", results["error"]
    assert planted[0].read_bytes() == b"PK not a package"
    assert not planted[1].exists() and sorted(p.name for p in shared.iterdir()) == [planted[0].name]


# ------------------------------------------------------------------ the benchmark command
@pytest.mark.slow
def test_the_benchmark_writes_its_table(fmus_dir, tmp_path, capsys):
    """A smoke test of `testbed bench` (its figures are never asserted: they are one machine's)."""
    from antenna_testbed.benchmarks.bench import COLUMNS

    code = main(["--fmus", str(fmus_dir), "bench", "--quick", "--no-sweep", "--repeats", "1",
                 "--out", str(tmp_path), "--quiet"])
    assert code == 0, capsys.readouterr().err
    table = pd.read_csv(tmp_path / "benchmarks.csv")
    assert list(table.columns) == COLUMNS
    assert {"core", "orchestrator-gauss-seidel"} <= set(table.implementation)
    assert set(table.scenario) == {"large-step", "sine-16Hz"}
    report = json.loads((tmp_path / "benchmarks.json").read_text())
    for _, row in table.iterrows():
        if pd.isna(row.us_per_step):
            # an implementation that cannot run is a row without figures and a reason, not a failure
            assert report["unavailable"][f"{row.scenario}/{row.implementation}"]
            continue
        assert row.us_per_step > 0
        assert row.real_time_factor == pytest.approx(5000.0 / row.us_per_step, rel=1e-4)
        tag = row.implementation[row.implementation.index("["):] if "[" in row.implementation else ""
        core = table[(table.scenario == row.scenario) & (table.implementation == "core" + tag)].us_per_step.iloc[0]
        assert row.ratio_to_core == pytest.approx(row.us_per_step / core, rel=1e-4)
    assert set(report["unavailable"]) == {f"{r.scenario}/{r.implementation}" for r in table.itertuples()
                                          if pd.isna(r.us_per_step)}
    assert report["machine"]["cpu_count"] >= 1 and "where_the_time_goes" in report["profile"]
    code = main(["--fmus", str(fmus_dir), "bench", "--quick", "--no-sweep", "--out", str(tmp_path), "--quiet"])
    assert code == 2 and "already exist" in capsys.readouterr().err
