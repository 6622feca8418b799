"""testbed sweep: specs checked up front, runs on Dask equal to serial runs, failures kept, resume."""

import json

import numpy as np
import pandas as pd
import pytest

from orchestrator.cli import main
from orchestrator.sweep import METRICS, LocalScheduler, Sweep, SweepError, SweepInterrupted, build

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


# ------------------------------------------------------------------ the specification
def test_a_grid_is_every_combination_and_values_are_checked_before_running():
    plan, runs, fixed = build(STEPS)
    assert runs == [{"PositionController.k_p": kp, "RateLoop.k_rate": kr} for kp in (4.0, 8.0) for kr in (1.0, 1.2)]
    assert fixed == {"Plant": {"encoder_resolution": 0.0}}
    assert plan["kind"] == "time" and plan["stop"] == pytest.approx(1.5)
    with pytest.raises(SweepError, match="RateLoop.k_rate = 500 1 is out of range; allowed: 0 to 100"):
        build(dict(STEPS, grid={"RateLoop.k_rate": [1.0, 500.0]}))
    with pytest.raises(SweepError, match="unknown parameter 'k_pp' of RateLoop"):
        build(dict(STEPS, grid={"RateLoop.k_pp": [1.0]}))
    with pytest.raises(SweepError, match="either a grid or a random sample"):
        build(dict(STEPS, random={"samples": 3, "parameters": {"RateLoop.k_rate": {"min": 1, "max": 2}}}))
    with pytest.raises(SweepError, match="unknown scenario|allowed"):
        build(dict(STEPS, scenario="medium-step"))


def test_a_random_sample_is_reproducible_from_its_seed():
    spec = {"scenario": "small-step", "random": {"samples": 5, "seed": 7, "parameters": {
        "PositionController.tau_ff": {"min": 0.005, "max": 0.02},
        "RateLoop.k_rp": {"min": 1.0, "max": 2.0, "log": True}, "Backlash.mode": {"values": [1, 2]}}}}
    _, a, _ = build(spec)
    _, b, _ = build(spec)
    assert a == b and len(a) == 5
    assert all(0.005 <= r["PositionController.tau_ff"] <= 0.02 and r["Backlash.mode"] in (1, 2) for r in a)
    _, c, _ = build({**spec, "random": {**spec["random"], "seed": 8}})
    assert c != a


# ------------------------------------------------------------------ serial: failures, files, resume
def test_a_run_that_raises_is_reported_with_its_parameters_and_does_not_stop_the_others(fmus_dir, tmp_path, capsys):
    spec = tmp_path / "jacobi.toml"
    spec.write_text('name = "jacobi"\nscenario = "small-step"\nstop_time = 1.0\nmaster = "jacobi"\n'
                    '[grid]\n"RateLoop.k_rate" = [0.3, 1.2, 0.25]\n')
    code = main(["--fmus", str(fmus_dir), "sweep", str(spec), "--serial", "--out", str(tmp_path), "--quiet"])
    err = capsys.readouterr().err
    assert code == 0
    table = pd.read_csv(tmp_path / "jacobi.csv")
    assert list(table.status) == ["ok", "failed", "ok"]
    bad = table.iloc[1]
    assert bad["RateLoop.k_rate"] == 1.2 and "jacobi run diverged" in bad["error"]
    assert np.isnan(bad["peak_rate_deg_s"]) and table.peak_rate_deg_s[[0, 2]].notna().all()
    assert "run 1 failed (RateLoop.k_rate=1.2): DivergenceError: jacobi run diverged" in err
    meta = json.loads((tmp_path / "jacobi.json").read_text())
    assert meta["complete"] and meta["failed"] == 1 and meta["runs"] == 3
    assert not (tmp_path / "jacobi.journal.jsonl").exists()
    # results are not overwritten silently
    code = main(["--fmus", str(fmus_dir), "sweep", str(spec), "--serial", "--out", str(tmp_path), "--quiet"])
    assert code == 2 and "already exist" in capsys.readouterr().err


def test_an_interrupted_sweep_keeps_its_runs_and_resumes(fmus_dir, tmp_path):
    fresh = Sweep(STEPS, fmus=fmus_dir, out=tmp_path / "fresh").run("serial")

    def stop_after_two(done, total, failed):
        if done == 2:
            raise KeyboardInterrupt

    sweep = Sweep(STEPS, fmus=fmus_dir, out=tmp_path)
    with pytest.raises(SweepInterrupted, match="2 of 4 runs done"):
        sweep.run("serial", progress=stop_after_two)
    assert len(pd.read_csv(tmp_path / "steps.csv")) == 2          # the runs done are in the table
    assert not json.loads((tmp_path / "steps.json").read_text())["complete"]
    with pytest.raises(SweepError, match="unfinished sweep: pass --resume to finish it, or --force"):
        Sweep(STEPS, fmus=fmus_dir, out=tmp_path).run("serial")      # no silent restart
    ran = []
    resumed = Sweep(STEPS, fmus=fmus_dir, out=tmp_path).run(
        "serial", resume=True, progress=lambda done, total, failed: ran.append(done))
    assert ran == [3, 4]                                             # only the two left were run
    same(metrics(resumed), metrics(fresh))
    assert json.loads((tmp_path / "steps.json").read_text())["complete"]
    with pytest.raises(SweepError, match="belongs to another sweep"):
        other = Sweep(dict(STEPS, stop_time=1.0), fmus=fmus_dir, out=tmp_path)
        other.journal.write_text(json.dumps({"spec_hash": "0"}) + "\n")
        other.run("serial", resume=True)


def test_series_and_parquet_on_request(fmus_dir, tmp_path):
    spec = dict(STEPS, grid={"PositionController.k_p": [8.0]})
    Sweep(spec, fmus=fmus_dir, out=tmp_path, parquet=True, series=True).run("serial")
    series = pd.read_csv(tmp_path / "steps" / "run-0000.csv")
    assert series["Plant.antenna_position"].iloc[-1] == pytest.approx(0.02, abs=0.002)
    assert len(series) == 301
    table, parquet = pd.read_csv(tmp_path / "steps.csv"), pd.read_parquet(tmp_path / "steps.parquet")
    assert list(parquet.columns) == list(table.columns) and len(parquet) == len(table) == 1
    assert parquet.settling_time_s[0] == pytest.approx(table.settling_time_s[0], rel=1e-9)


def test_a_frequency_response_sweep_gives_the_bandwidth(fmus_dir, tmp_path):
    spec = {"name": "bw", "scenario": "frequency-response", "set": {"Plant.encoder_resolution": 0.0},
            "grid": {"PositionController.tau_ff": [0.011]},
            "frequency_response": {"loop": "position", "frequencies_hz": [4, 12, 16, 20, 30],
                                   "amplitude": 1e-6, "discard": 2.0, "periods": 4}}
    (res,) = Sweep(spec, fmus=fmus_dir, out=tmp_path).run("serial")
    assert res["status"] == "ok", res["error"]
    assert 10.0 < res["metrics"]["bandwidth_hz"] < 30.0
    assert np.isnan(res["metrics"]["settling_time_s"])


# ------------------------------------------------------------------ Dask
def test_a_local_cluster_gives_the_serial_results(fmus_dir, tmp_path):
    serial = Sweep(JACOBI, fmus=fmus_dir, out=tmp_path / "serial").run("serial")
    sweep = Sweep(JACOBI, fmus=fmus_dir, out=tmp_path / "dask")
    parallel = sweep.run("local", workers=2)
    same(metrics(parallel), metrics(serial))
    assert parallel[1]["status"] == "failed" and "diverged" in parallel[1]["error"]
    assert pd.read_csv(tmp_path / "dask" / "jacobi.csv").status.tolist() == ["ok", "failed", "ok"]


@pytest.mark.slow
def test_an_external_scheduler_gives_the_serial_results(fmus_dir, tmp_path):
    serial = Sweep(STEPS, fmus=fmus_dir, out=tmp_path / "serial").run("serial")
    with LocalScheduler(workers=2) as address:
        assert address.startswith("tcp://127.0.0.1:")
        remote = Sweep(STEPS, fmus=fmus_dir, out=tmp_path / "remote").run("scheduler", scheduler=address)
        failing = Sweep(JACOBI, fmus=fmus_dir, out=tmp_path / "remote").run("scheduler", scheduler=address)
    same(metrics(remote), metrics(serial))
    assert len({r["worker"] for r in remote}) >= 1
    assert [r["status"] for r in failing] == ["ok", "failed", "ok"]


def test_an_unreachable_scheduler_is_an_error_naming_it(fmus_dir, tmp_path, capsys):
    import socket

    with socket.socket() as s:       # a free port on 127.0.0.1 that nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    code = main(["--fmus", str(fmus_dir), "sweep", "--scenario", "small-step", "--grid", "RateLoop.k_rate=1.0",
                 "--scheduler", f"tcp://127.0.0.1:{port}", "--connect-timeout", "2", "--out", str(tmp_path),
                 "--quiet"])
    assert code == 2
    assert f"--scheduler tcp://127.0.0.1:{port}: cannot connect" in capsys.readouterr().err


# ------------------------------------------------------------------ the benchmark command
@pytest.mark.slow
def test_the_benchmark_writes_its_table(fmus_dir, tmp_path, capsys):
    """A smoke test of `testbed bench` (its figures are never asserted: they are one machine's)."""
    from benchmarks.bench import COLUMNS

    code = main(["--fmus", str(fmus_dir), "bench", "--quick", "--no-sweep", "--repeats", "1",
                 "--out", str(tmp_path), "--quiet"])
    assert code == 0, capsys.readouterr().err
    table = pd.read_csv(tmp_path / "benchmarks.csv")
    assert list(table.columns) == COLUMNS
    assert {"core", "orchestrator-gauss-seidel"} <= set(table.implementation)
    assert set(table.scenario) == {"large-step", "sine-16Hz"}
    core = table[table.implementation == "core"]
    assert (core.ratio_to_core == 1.0).all()
    report = json.loads((tmp_path / "benchmarks.json").read_text())
    assert report["machine"]["cpu_count"] >= 1 and "where_the_time_goes" in report["profile"]
    # an implementation that cannot run is a row without figures and a reason, not a failure
    for key, reason in report["unavailable"].items():
        assert reason
    code = main(["--fmus", str(fmus_dir), "bench", "--quick", "--no-sweep", "--out", str(tmp_path), "--quiet"])
    assert code == 2 and "already exist" in capsys.readouterr().err
