"""Table 3 reproduced through the FMUs (co-simulated), against the paper and the linear model."""

import math

import numpy as np
import pandas as pd
import pytest

from antenna_testbed.components.design import linear
from antenna_testbed.components.cores.units import DEG
from antenna_testbed.orchestrator.studies import reproduce
from antenna_testbed.orchestrator.frontends.cli import main

IDEAL = reproduce.IDEAL


def measured_bandwidth(ssp, loop, freqs, amplitude, params):
    freqs = np.asarray(freqs, float)
    g = reproduce.measure_response(ssp, loop, freqs, amplitude, params)
    return reproduce.bandwidth(freqs, g, loop)


@pytest.mark.slow
def test_rate_loop_bandwidth(ssp):
    # Table 3 / Fig. 11: rate-loop bandwidth 70 Hz
    bw = measured_bandwidth(ssp, "rate", [0.5, 60, 65, 70, 75, 80], reproduce.RATE_AMPLITUDE, IDEAL)
    assert 63.0 <= bw <= 77.0
    assert bw == pytest.approx(linear.bandwidth(linear.rate_loop_ss()), rel=0.05)


@pytest.mark.slow
def test_position_loop_bandwidth_with_feedforward(ssp):
    # Section II.C's direct feedforward: small-signal bandwidth 40 Hz, the linear model's
    bw = measured_bandwidth(ssp, "position", [30, 35, 38, 40, 42, 45, 50], reproduce.POSITION_AMPLITUDE, IDEAL)
    assert bw == pytest.approx(linear.bandwidth(linear.position_loop_ss()), rel=0.02)
    # Table 3 / Fig. 12's 16 Hz: where the acceleration limit acts on the sine (0.23 mdeg; the
    # amplitude is the one value fitted to the figure, the paper does not give it)
    bw = measured_bandwidth(ssp, "position", [12, 14, 15, 16, 17, 18, 20], reproduce.FF_AMPLITUDE_16HZ, IDEAL)
    assert 14.4 <= bw <= 17.6


@pytest.mark.slow
def test_position_loop_bandwidth_without_feedforward(ssp):
    # Fig. 12: 1.6 Hz without feedforward
    params = {"Plant": {"encoder_resolution": 0.0}, "PositionController": {"k_ff": 0.0}}
    bw = measured_bandwidth(ssp, "position", [1.2, 1.4, 1.5, 1.6, 1.8], reproduce.POSITION_AMPLITUDE, params)
    assert 1.44 <= bw <= 1.76
    lin = linear.bandwidth(linear.position_loop_ss({"PositionController": {"k_ff": 0.0}}))
    assert bw == pytest.approx(lin, rel=0.05)


@pytest.mark.slow
def test_a_large_sine_is_not_linear(ssp):
    # at 16 Hz the acceleration limit cuts in above 0.14 mdeg: the gain of a 1 mdeg sine falls
    f = np.array([16.0])
    small = abs(reproduce.measure_response(ssp, "position", f, 1e-6 * DEG, IDEAL)[0])
    large = abs(reproduce.measure_response(ssp, "position", f, 1e-3 * DEG, IDEAL)[0])
    assert large < 0.8 * small


def test_small_step_settling_time_follows_the_cpp_law(ssp):
    # Table 3: 0.7 s. Not reached with Eq. (4) as printed (REPORT.md): the error halves at
    # k_o = 1/s (ln 2 = 0.69 s) before k_v = 5/s finishes: ln(10 mdeg / 0.4 mdeg) / 5 = 0.64 s more
    res = reproduce.run(ssp, "small-step", IDEAL)
    m = reproduce.step_metrics(res.time, res["Plant.antenna_position"] / DEG, 0.02)
    assert m["settling_2pct"] == pytest.approx(math.log(2) / 1.0 + math.log(10 / 0.4) / 5.0, abs=0.05)
    assert m["settling_2pct"] < 2.0  # Section IV: the requirement, 2 s or less
    assert m["overshoot"] < 0.01


@pytest.mark.parametrize("name", ["rate-offset-5", "rate-offset-100"])
def test_rate_offset_steady_state_error_is_zero(ssp, name):
    # Table 3: steady-state error 0 mdeg
    from antenna_testbed.orchestrator.studies import analysis
    res = reproduce.run(ssp, name, IDEAL)
    err = (res.inputs["position_command"] - res["Plant.antenna_position"]) / DEG * 1e3
    assert analysis.steady_state_error(res.time, err, 2.0).max_abs < 1e-3
    res = reproduce.run(ssp, name)
    err = (res.inputs["position_command"] - res["Plant.encoder_position"]) / DEG * 1e3
    assert analysis.steady_state_error(res.time, err, 2.0).max_abs < 2.5


@pytest.mark.slow
def test_reproduce_writes_table3_report_and_plots(fmus_dir, tmp_path, capsys):
    """The whole job in its quick mode: every file, Table 3 with its basis, a report whose figures are
    those of table3.csv, and nothing overwritten without --force."""
    assert main(["--fmus", str(fmus_dir), "reproduce", "--quick", "--out", str(tmp_path), "--quiet"]) == 0
    for name in reproduce.FILES:
        assert (tmp_path / name).is_file(), name
    table = pd.read_csv(tmp_path / "table3.csv")
    assert list(table.columns) == ["key", "quantity", "unit", "paper", "model", "basis", "method"]
    assert len(table) == 8
    basis = dict(zip(table.key, table.basis))
    assert {k for k, b in basis.items() if b == "calibrated"} == {"rate_loop_bandwidth", "position_loop_bandwidth_ff"}
    model = dict(zip(table.key, table.model))
    assert 63 <= model["rate_loop_bandwidth"] <= 77
    assert 14.4 <= model["position_loop_bandwidth_ff"] <= 17.6
    # the two readings of Eq. (4), both in the 2 % band: 1.33 s as printed (k_o first), 0.78 s with k_v
    assert model["settling_time"] == pytest.approx(1.33, abs=0.03)
    assert model["settling_time_kv"] == pytest.approx(0.78, abs=0.03)
    report = (tmp_path / "REPORT.md").read_text()
    assert "![Fig. 11](fig11_rate_loop.png)" in report and "![Fig. 10](fig10_backlash.png)" in report
    assert " inf " not in report and "nan" not in report
    for row in table.itertuples():                                  # one figure per quantity, as in the table
        assert f"| {row.quantity} | " in report
    for png in ("fig10_backlash.png", "fig12_position_loop.png", "no_cpp.png", "friction.png", "lqg_gusts.png",
                "lqg_loops.png"):
        assert (tmp_path / png).read_bytes()[:4] == b"\x89PNG"
    # the LQG section (issue 12): through the packages with the Wind, its figures those of its table
    gusts = pd.read_csv(tmp_path / "lqg_gusts.csv")
    assert set(gusts.rate_controller) == {"proportional", "lqg"}
    by = {k: g.set_index(["mean_speed_m_s", "seed"]).rms_error_mdeg for k, g in gusts.groupby("rate_controller")}
    assert (by["lqg"] <= 0.5 * by["proportional"]).all()
    assert "## The LQG rate controller in gusts (issue 12)" in report and "![LQG in gusts](lqg_gusts.png)" in report
    for row in gusts[gusts.rate_controller == "lqg"].itertuples():
        assert f"| {row.mean_speed_m_s:g} | {row.seed} | " in report and f" {row.rms_error_mdeg:.3f} |" in report
    assert "largest difference of the antenna position proportional (the paper's) 0 deg, LQG 0 deg" in report
    assert "stopped at" in report and "--design LQGDesign.design_wind_speed=" in report
    # a second run does not overwrite without --force
    assert main(["--fmus", str(fmus_dir), "reproduce", "--out", str(tmp_path), "--quiet"]) == 2
    assert "already exist" in capsys.readouterr().err


def _marked_points_under_text(fig):
    """[(text, (x, y) in pixels)] of every marker of an axes that lies under (within a marker's size of) a
    text drawn on that axes."""
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    hits = []
    for ax in fig.axes:
        for text in ax.texts:
            box = text.get_window_extent(renderer)
            for line in ax.get_lines():
                if line.get_marker() in (None, "None", "", " ") or not len(line.get_xdata()):
                    continue
                r = line.get_markersize() * fig.dpi / 72 / 2
                for x, y in ax.transData.transform(np.column_stack(line.get_data())):
                    if box.x0 - r <= x <= box.x1 + r and box.y0 - r <= y <= box.y1 + r:
                        hits.append((text.get_text(), (round(x), round(y))))
    return hits


def test_fig12_names_the_papers_points_without_text_over_the_markers():
    """Fig. 12: the paper's -3 dB points are named in the legend; no text lies over a marker (before: 'paper
    1.6 Hz' and 'paper 16 Hz' were written over the measured points beside them). The responses are the
    linear model's at the full plan's frequencies, so the markers sit where the measured ones do."""
    from antenna_testbed.orchestrator.studies import report

    freqs = reproduce.Plan().position_freqs
    rep = reproduce.Reproduction(plan=reproduce.Plan())
    for key, params, amplitude in (("ff", {}, ""), ("ff_16", reproduce.FILTERED_FF, "0.23 mdeg"),
                                   ("ff_filtered", reproduce.FILTERED_FF, ""), ("noff", reproduce.NO_FF, "")):
        ss = linear.position_loop_ss(params)
        g = linear.freq_response(ss, freqs)
        rep.responses[key] = reproduce.Response(freqs, g, linear.bandwidth(ss), linear=g, amplitude=amplitude)
    plt = report._plt()
    fig = report.fig12(rep, plt)
    try:
        fig.tight_layout()
        assert _marked_points_under_text(fig) == []
        legend = " ".join(t.get_text() for t in fig.axes[0].get_legend().get_texts())
        assert "paper" in legend and "1.6 Hz" in legend and "16 Hz" in legend
    finally:
        plt.close(fig)


def test_fig13_shows_the_acceleration_limit_respected_without_the_encoders_chatter(ssp):
    """Fig. 13's acceleration panel: the rate's differences over 0.1 s (so the axis says), within the limit
    everywhere and reaching it where the limiter acts, and after 10 s, where the encoder's counts made the 5 ms
    differences chatter up to the limit, well inside it (before: the 5 ms differences, the panel all chatter)."""
    from antenna_testbed.orchestrator.studies import report

    rep = reproduce.Reproduction(plan=reproduce.Plan(quick=True))
    for label, name, params in (("small-step", "small-step", None), ("small-step-ideal", "small-step", IDEAL),
                                ("large-step", "large-step", None), ("large-step-ideal", "large-step", IDEAL)):
        rep.runs[label] = (reproduce.run(ssp, name, params), name)
    rep.cpp_switch = {"time": 11.6, "peak_acceleration": 1.4}
    plt = report._plt()
    fig = report.fig13(rep, plt)
    try:
        panel = fig.axes[3]
        assert "over 100 ms" in panel.get_ylabel()
        lines = {line.get_label(): line for line in panel.get_lines()}
        encoder = lines[report.ENCODER]
        t, acc = np.asarray(encoder.get_xdata()), np.asarray(encoder.get_ydata())
        assert np.max(np.abs(acc)) <= report.A_MAX * (1 + 1e-6)
        assert np.max(np.abs(acc)) >= 0.99 * report.A_MAX                # the limiter's plateaus
        assert np.max(np.abs(acc[t > 10.0])) < 0.5 * report.A_MAX           # the 5 ms differences: 1.399
        ideal = np.asarray(lines["ideal encoder"].get_ydata())
        assert np.max(np.abs(ideal)) <= report.A_MAX * (1 + 1e-6)
    finally:
        plt.close(fig)
