"""The LQG rate controller (components.cores.lqg, components.design.lqg_design): design, loops, gusts, limits.

The closed loops run in plain Python (components.cores.loop.ClosedLoop on the wiring variants of
components.cores.wiring), the linear ones on the full 10-state plant (components.design.lqg_design)."""

import dataclasses
import math

import numpy as np
import pytest

from antenna_testbed.components.design import lqg_design as D, linear
from antenna_testbed.components.cores.lqg import DesignError, LQGRateLoop
from antenna_testbed.components.cores.parameters import SAMPLE_TIME, check, defaults, table
from antenna_testbed.components.cores.rate_loop import RateLoop
from antenna_testbed.components.cores.units import DEG
from antenna_testbed.components.cores.wiring import CORES, LQG_RATE_LOOP, LQG_WIND, WIND

IDEAL = {"Plant": {"encoder_resolution": 0.0}}
NO_FF = {"PositionController": {"k_ff": 0.0}}


@pytest.fixture(scope="module")
def loops():
    """Linear rate and position loops (with and without feedforward) of both rate controllers."""
    out = {}
    for kind in ("proportional", "lqg"):
        ctrl = D.controller(kind)
        out[kind] = {"ctrl": ctrl, "rate": D.rate_loop(ctrl), "position": D.position_loop(ctrl),
                     "position_noff": D.position_loop(ctrl, NO_FF)}
    return out


# ------------------------------------------------------------------ the design
def test_the_design_is_computed_from_the_table_and_carried_as_plain_lists():
    d = D.design()
    assert d["states"][-1] == "disturbance_torque" and "antenna_rate" in d["states"]
    n = len(d["states"])
    assert len(d["A"]) == n and all(len(r) == n for r in d["A"])
    for key in ("B", "C", "L", "K"):
        assert len(d[key]) == n and all(type(x) is float for x in d[key]), key
    # what the build writes into the FMU is this design, and it loads without NumPy
    namespace = {}
    exec(D.data_module().decode(), namespace)
    assert namespace["DESIGN"] == d
    # another plant, another design: nothing is typed in
    heavier = D.design({"Plant": {"J_a": 2.0}})
    assert heavier["B"] != d["B"] and heavier["L"] != d["L"]
    with pytest.raises(D.LQGDesignError, match=r"unknown component\(s\) \['Backlash'\]"):
        D.design({"Backlash": {}})


def test_the_lqr_gain_is_the_papers_proportional_gain():
    """The weights are calibrated so that the LQR's gain on the rate is k_rate k_rp (Section II.A.3:
    the test bed used the proportional part of the LQG controller)."""
    d = D.design()
    rate = RateLoop()
    assert d["reduced_model"]["lqr_gain"] == pytest.approx(rate.feedback_gain, rel=1e-6)
    q, r = defaults("LQGDesign")["rate_weight"], defaults("LQGDesign")["torque_weight"]
    assert q / r == pytest.approx(D.weight_ratio_for_gain(rate.feedback_gain), rel=1e-6)
    # the gain grows with the weight ratio, as an LQR's does
    a, b, _ = D.reduced_model()
    assert D.lqr_gain(a, b, 2 * q, r) > D.lqr_gain(a, b, q, r) > D.lqr_gain(a, b, q / 2, r)


def test_the_design_plant_is_the_linear_models():
    """lqg_design.plant_model is components.design.linear.plant_discrete with the disturbance column added,
    which is the plant's own exact step for a disturbance torque."""
    phi, g_u, g_d, rows = D.plant_model()
    phi_l, gamma_l, c_rate = linear.plant_discrete()
    np.testing.assert_allclose(phi, phi_l, rtol=0, atol=1e-12 * np.abs(phi_l).max())
    np.testing.assert_allclose(g_u, gamma_l, rtol=1e-12, atol=1e-12 * np.abs(gamma_l).max())
    np.testing.assert_array_equal(rows["motor_rate"], c_rate)
    # the disturbance column: what a torque on the antenna adds to one step of the plant core, the
    # meshes preloaded by the countertorque (the linear model's contact mode)
    import copy

    from antenna_testbed.components.cores.backlash import Backlash
    from antenna_testbed.components.cores.plant import Plant, TA, WA
    plant = Plant(encoder_resolution=0.0)
    t1, t2 = Backlash().output(0.0)
    for _ in range(200):
        plant.step(t1, t2)
    with_torque = copy.deepcopy(plant)
    plant.step(t1, t2)
    with_torque.step(t1, t2, 1.0)
    dx = np.array(with_torque.x) - np.array(plant.x)
    assert dx[WA] == pytest.approx(g_d[WA], rel=1e-6) and dx[TA] == pytest.approx(g_d[TA], rel=1e-6)


def test_the_reduced_model_keeps_the_slow_mode_and_the_dc_gains():
    a, b, b_d = D.reduced_model()
    phi, g_u, g_d, rows = D.plant_model()
    poles = np.abs(np.linalg.eigvals(phi))
    assert np.sort(poles)[-2] == pytest.approx(a, rel=1e-12)      # the slowest mode but the angle's z = 1
    assert np.sort(poles)[-3] < 0.6                                 # the rest settle in three samples
    dt, n = SAMPLE_TIME, defaults("Plant")["N_g"]
    j_eff = dt / b_d
    assert b / b_d == pytest.approx(n, rel=1e-6)
    assert 3.1 < j_eff < 3.3                                       # 2.79 kg m2 and the current loops' lag
    err = D.reduction_error()
    assert err["torque"][0] < 0.12 and err["disturbance"][0] < 0.12
    assert D.reduction_error(freqs_hz=[0.01])["torque"][0] < 1e-4             # DC-matched
    assert D.reduction_error(freqs_hz=[0.1])["torque"][0] < 1e-3
    assert D.reduction_error(freqs_hz=[1.0])["torque"][0] < 5e-3


@pytest.mark.parametrize("change, fragment", [
    (lambda d: d.update(L=d["L"][:-1]), "design['L']"),
    (lambda d: d["K"].__setitem__(0, math.nan), "design['K'][0] = nan is not a finite number"),
    (lambda d: d.update(N="1"), "design['N'] = '1' is not a finite number"),
    (lambda d: d.update(states=d["states"][:-1] + ["wind"]), "lacks disturbance_torque"),
    (lambda d: d["A"].pop(), "design['A']"),
])
def test_a_design_that_does_not_fit_is_refused(change, fragment):
    d = D.design()
    change(d)
    with pytest.raises(DesignError) as err:
        LQGRateLoop(d)
    assert fragment in str(err.value)


def test_the_design_parameters_are_documented():
    for comp in ("LQGDesign", "LQGRateLoop"):
        for name, p in table(comp).items():
            assert p.description and p.unit and p.origin in ("chosen", "calibrated"), name
            assert p.source.startswith(p.origin + ":"), name
            assert check(comp, name, p.value) == p.value
    assert defaults("LQGRateLoop")["torque_limit"] == pytest.approx(
        2 * defaults("Plant")["T_max"] - defaults("Backlash")["countertorque_ratio"] * defaults("Plant")["T_max"])


# ------------------------------------------------------------------ the linear loops on the full plant
def test_the_loop_assembly_is_the_linear_models(loops):
    """With the proportional controller, lqg_design's loops are components.design.linear's, to 1e-9."""
    f = [0.3, 3.0, 30.0, 90.0]
    p = loops["proportional"]
    for mine, theirs in ((D.siso(p["rate"]), linear.rate_loop_ss()),
                         (D.siso(p["position"]), linear.position_loop_ss()),
                         (D.siso(p["position_noff"]), linear.position_loop_ss(NO_FF))):
        np.testing.assert_allclose(linear.freq_response(mine, f), linear.freq_response(theirs, f), rtol=1e-9)


def test_the_closed_loops_are_stable(loops):
    lq = loops["lqg"]
    for name in ("rate", "position", "position_noff"):
        radius = np.max(np.abs(np.linalg.eigvals(lq[name][0])))
        assert radius < 0.9945, name                    # the position loop's slow PI pole, 0.99415
    d = D.design()
    a, c, gain = np.array(d["A"]), np.array(d["C"]), np.array(d["L"])
    estimator = np.linalg.eigvals(a @ (np.eye(len(c)) - np.outer(gain, c)))
    assert np.max(np.abs(estimator)) < 0.7                           # the current estimator's error


def test_the_static_gain_is_one_and_the_bandwidths_are_the_proportional_loops(loops):
    p, lq = loops["proportional"], loops["lqg"]
    assert linear.dc_gain(D.siso(lq["rate"])) == pytest.approx(1.0, abs=1e-9)
    for name in ("rate", "position", "position_noff"):
        ours, theirs = linear.bandwidth(D.siso(lq[name])), linear.bandwidth(D.siso(p[name]))
        assert ours >= theirs * (1 - 1e-6), name                   # no lower than today's
    assert linear.bandwidth(D.siso(lq["rate"])) > 70.0
    assert linear.bandwidth(D.siso(lq["position"])) >= 40.09       # 40.1 Hz with feedforward
    assert linear.bandwidth(D.siso(lq["position_noff"])) >= 1.5027  # 1.50 Hz without


def test_the_gusts_are_rejected_where_they_act(loops):
    """Antenna rate per disturbance torque: at 0.1 and 1 Hz less than a tenth of the proportional loop's,
    at 5 Hz less than half; the price is paid above (at 20 Hz the LQG loop lets more through)."""
    f = [0.1, 1.0, 5.0, 20.0]
    ours = np.abs(linear.freq_response(D.siso(loops["lqg"]["rate"], 0, 1), f))
    theirs = np.abs(linear.freq_response(D.siso(loops["proportional"]["rate"], 0, 1), f))
    assert np.all(ours[:2] < 0.1 * theirs[:2]) and ours[2] < 0.5 * theirs[2], (ours, theirs)
    assert ours[3] > theirs[3]


def test_the_margins_at_the_plant_input(loops):
    """The Kalman filter's speed is chosen so that the gain margin is no smaller than the proportional
    loop's (LQGDesign.design_wind_speed); a filter designed for a stronger wind has less."""
    p = D.margins(loops["proportional"]["ctrl"], "rate")
    ours = D.margins(loops["lqg"]["ctrl"], "rate")
    assert ours["gain_margin_db"] >= p["gain_margin_db"]
    assert ours["phase_margin_deg"] > 35.0
    faster = D.margins(D.controller_ss(D.design({"LQGDesign": {"design_wind_speed": 10.0}})), "rate")
    assert faster["gain_margin_db"] < ours["gain_margin_db"] - 2.0
    position = D.margins(loops["lqg"]["ctrl"], "position")
    assert position["gain_margin_db"] > 6.0 and position["phase_margin_deg"] > 35.0
    assert position["gain_reduction_margin_db"] > 20.0


# ------------------------------------------------------------------ the plain-Python loops
def fitted_gain(amplitude, y, f_hz):
    k = np.arange(len(y))
    half = slice(len(y) // 2, None)
    w = 2.0 * math.pi * f_hz * SAMPLE_TIME
    basis = np.column_stack([np.sin(w * k), np.cos(w * k), np.ones(len(y))])[half]
    (a_s, a_c, _), *_ = np.linalg.lstsq(basis, np.asarray(y)[half], rcond=None)
    return complex(a_s, a_c) / amplitude


@pytest.mark.parametrize("f_hz", [5.0, 60.0])
def test_the_core_in_the_loop_is_the_linear_design(loops, f_hz):
    """A small rate sine through ClosedLoop with the LQG core equals lqg_design's rate loop."""
    amp = 1e-4                                                      # deg/s
    loop = D.closed_loop(IDEAL, wiring=LQG_RATE_LOOP)
    u = amp * np.sin(2 * math.pi * f_hz * SAMPLE_TIME * np.arange(600))
    y = [o["antenna_rate"] / DEG for o in loop.run(u)]
    model = linear.freq_response(D.siso(loops["lqg"]["rate"]), [f_hz])[0]
    measured = fitted_gain(amp, y, f_hz)
    assert abs(abs(measured) / abs(model) - 1) < 0.005
    assert abs(math.degrees(np.angle(measured / model))) < 0.5


def test_a_rate_command_is_followed_exactly_under_a_steady_wind():
    """Static gain 1 under a constant torque on the antenna (a wind without gusts): the LQG loop runs
    at the commanded rate; the proportional loop's rate is off by T / (N_g k_rate k_rp)."""
    steady = {"Wind": {"turbulence_intensity": 0.0, "mean_speed": 10.0}}
    command = 0.5                                                   # deg/s
    rates = {}
    for name, wiring in (("lqg", LQG_WIND), ("proportional", WIND)):
        open_loop = wiring.opened(next(k for k in wiring.links if k.input == "rate_command"))
        out = D.closed_loop(dict(steady, **IDEAL), wiring=open_loop).run([command] * 400)
        rates[name] = out[-1]["motor_rate"] / DEG                   # the rate the loop measures
    assert rates["lqg"] == pytest.approx(command, rel=1e-9)
    assert abs(rates["proportional"] / command - 1) > 0.1           # the torque pushes it 24 % faster


class Recording(LQGRateLoop):
    """The LQG core, keeping every sample's outputs."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.record = []

    def signals(self, rate_command, rate_feedback):
        out = super().signals(rate_command, rate_feedback)
        self.record.append(out)
        return out


def recording_loop(params):
    wiring = dataclasses.replace(LQG_WIND, cores=dict(CORES, LQGRateLoop=Recording))
    return D.closed_loop(params, wiring=wiring)


def test_the_estimator_converges_to_the_wind_torque():
    steady = recording_loop({"Wind": {"turbulence_intensity": 0.0, "mean_speed": 10.0}})
    out = steady.run([0.0] * 200)
    torque = out[-1]["disturbance_torque"]
    d_hat = [r[2] for r in steady.cores["LQGRateLoop"].record]
    assert torque == pytest.approx(1.0390817701748241, rel=1e-12)  # g V^2
    assert abs(d_hat[40] - torque) < 1e-3 * torque                 # 0.2 s
    assert abs(d_hat[-1] - torque) < 1e-9 * torque
    # in gusts: the estimate of sample k follows the torque that acted before it, to 10 % of its sd
    gusty = recording_loop({"Wind": {"mean_speed": 10.0, "seed": 3}})
    out = gusty.run([0.0] * 4000)
    torques = np.array([o["disturbance_torque"] for o in out])
    d_hat = np.array([r[2] for r in gusty.cores["LQGRateLoop"].record])
    err = d_hat[400:] - torques[399:-1]
    assert np.sqrt(np.mean(err ** 2)) < 0.1 * np.std(torques)


def rms_servo_error(wiring, wind, seconds=30.0, skip=10.0):
    """RMS and peak of command - antenna position (rad), command 0, after ``skip`` s."""
    n = int(round(seconds / SAMPLE_TIME))
    out = D.closed_loop({"Wind": wind}, wiring=wiring).run([0.0] * n)
    e = np.array([-o["antenna_position"] for o in out])[int(round(skip / SAMPLE_TIME)):]
    return math.sqrt(np.mean(e ** 2)), np.max(np.abs(e)), max(abs(o["torque_command"]) for o in out)


@pytest.mark.parametrize("speed, seed", [(10.0, 1), (10.0, 2), (20.0, 3)])
def test_the_servo_error_in_gusts_is_at_most_half_the_proportional_loops(speed, seed):
    """The same gusts on both loops, the paper's PositionController around them, the 0.0025 deg encoder."""
    wind = {"mean_speed": speed, "seed": seed}
    p_rms, p_peak, _ = rms_servo_error(WIND, wind)
    lqg_rms, lqg_peak, torque = rms_servo_error(LQG_WIND, wind)
    assert lqg_rms <= 0.5 * p_rms, (lqg_rms / DEG * 1e3, p_rms / DEG * 1e3)
    assert lqg_peak < p_peak
    assert torque < 0.05 * defaults("LQGRateLoop")["torque_limit"]


# ------------------------------------------------------------------ the torque limit
def test_the_torque_limit_holds_and_the_estimator_does_not_wind_up():
    """A rate command far beyond the drives' torque: the command stays within torque_limit, each motor
    within T_max; after it, the loop comes back at once (the estimator was told the limited torque)."""
    loop = recording_loop(IDEAL)
    wiring = loop.wiring.opened(next(k for k in loop.wiring.links if k.input == "rate_command"))
    loop = D.closed_loop(dict(IDEAL, Wind={"mean_speed": 0.0}),
                      wiring=dataclasses.replace(wiring, cores=dict(CORES, LQGRateLoop=Recording)))
    limit, t_max = defaults("LQGRateLoop")["torque_limit"], defaults("Plant")["T_max"]
    out = loop.run([400.0] * 60 + [0.0] * 200)                      # deg/s: 6.98 rad/s wants ~12 N m
    torques = [o["torque_command"] for o in out]
    assert max(torques) == limit and max(abs(t) for t in torques) == limit
    assert max(max(abs(o["torque_command_1"]), abs(o["torque_command_2"])) for o in out) <= t_max * (1 + 1e-12)
    # back to rest within 0.1 s of the command's end, without overshooting backwards by more than 1 %
    rates = np.array([o["antenna_rate"] for o in out])
    peak = rates[:60].max()
    assert abs(rates[60 + 20]) < 0.01 * peak and rates[60:].min() > -0.01 * peak
    d_hat = [r[2] for r in loop.cores["LQGRateLoop"].record]
    assert abs(d_hat[-1]) < 1e-6                                    # no disturbance, and none estimated


def test_the_core_limits_its_output_and_keeps_its_state_out_of_outputs():
    core = LQGRateLoop(D.design(), torque_limit=0.5)
    assert core.output(100.0, 0.0) == 0.5 and core.output(-100.0, 0.0) == -0.5
    before = list(core.x_bar)
    core.signals(0.3, 0.1)
    core.output(0.3, 0.1)
    assert core.x_bar == before                                     # outputs change nothing
    core.advance(0.3, 0.1)
    assert core.x_bar != before
    twin = LQGRateLoop(D.design(), torque_limit=0.5)
    twin.signals(0.3, 0.2)                                          # another sample's inputs: not reused
    twin.advance(0.3, 0.1)
    assert twin.x_bar == core.x_bar
    core.reset()
    assert core.x_bar == before


def test_the_checkouts_core_carries_no_design_and_says_where_one_comes_from():
    """The run-time core never imports the design code (NumPy, SciPy): in the checkout it is given
    a design; only an FMU's build writes one into its copy (cores/_design.py)."""
    with pytest.raises(DesignError, match=r"carries no LQG design .* LQGRateLoop\(components\.design\.lqg_design"):
        LQGRateLoop()
    assert LQGRateLoop(D.design()).N == D.design()["N"]
