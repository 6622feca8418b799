"""The parameter table: every number of the model, declared once.

Each entry says where the number comes from: ``paper`` (a table, equation or
section of IPN Progress Report 42-157), ``chosen`` (the paper is silent; the
reason is given), or ``calibrated`` (chosen to reproduce a named figure of the
paper; how sensitive the result is to it is in REPORT.md).

Values are SI (rad, rad/s, N m, ...). ``display_unit`` is the paper's unit at
the edges (deg, deg/s); FMUs carry it as a DisplayUnit.

    python -m antenna_testbed.components.cores.parameters --markdown   # the table for docs/PARAMETERS.md
"""

import math
import sys
from dataclasses import dataclass

from .units import DEG, to_deg, to_rad

SAMPLE_TIME = 0.005
"""Communication step and controller sample time, s (Section II.A)."""


@dataclass(frozen=True)
class Param:
    name: str
    value: float
    unit: str
    description: str
    source: str
    component: str
    display_unit: str = ""
    min: float = -math.inf
    max: float = math.inf
    kind: str = "Real"          # Real, Integer or Boolean
    origin: str = "paper"       # paper, chosen or calibrated

    def display_value(self):
        """The value in the display unit (degrees for angles)."""
        return to_display(self.value, self.unit, self.display_unit)


def number(value):
    """``float(value)`` for a number as people type it. Python's float() also takes its own literal
    syntax, digit separators included ('1_0' is 10), which no spreadsheet or user means:
    a string with '_' raises ValueError, as any other text that is no number, and so does an int
    beyond a float's range."""
    if isinstance(value, str) and "_" in value:
        raise ValueError(f"could not convert string to float: {value!r}")
    try:
        return float(value)
    except OverflowError:              # an int of more than 308 digits: no float holds it
        raise ValueError(f"{value!r} is beyond the range of a float") from None


def to_display(value, unit, display_unit):
    """An SI value in its display unit: degrees (deg/s, ...) for an angle shown in degrees."""
    if display_unit and display_unit != unit and unit.startswith("rad"):
        return to_deg(value)
    return value


def from_display(value, unit, display_unit):
    """A value in its display unit back to SI."""
    if display_unit and display_unit != unit and unit.startswith("rad"):
        return to_rad(value)
    return value


_PARAMS = [
    # ---------------------------------------------------------------- Plant
    Param("R_a", 2.5, "Ohm", "Motor armature resistance", "Table 2", "Plant", min=1e-6, max=1e3),
    Param("L_a", 0.00737, "H", "Motor armature inductance", "Table 2", "Plant", min=1e-6, max=1.0),
    Param("J_m", 1.14e-5, "kg.m2", "Motor rotor inertia", "Table 2", "Plant", min=1e-9, max=1.0),
    Param("d_m", 4.52e-6, "N.m.s/rad", "Motor viscous damping, Eq. (3)", "Table 2", "Plant", min=0.0, max=1.0),
    Param("N_g", 280.0, "1", "Gear ratio motor to antenna (reducer and bull gear)", "Table 2", "Plant",
          min=1.0, max=1e5),
    Param("k_t", 0.206, "N.m/A", "Motor torque constant, Eq. (2)", "Table 2", "Plant", min=1e-6, max=100.0),
    Param("k_b", 0.206, "V.s/rad", "Back-EMF (armature) constant, Eq. (1)",
          "chosen: equals k_t in SI units (energy balance of the motor)", "Plant",
          min=0.0, max=100.0, origin="chosen"),
    Param("k_ip", 46.3, "V/A", "Current-feedback gain of the amplifier (armature volts per ampere of current error)",
          "chosen: a PI current amplifier whose integral gain k_ip R_a / L_a cancels the electrical "
          "pole, so the current loop is first order at k_ip / L_a = 2 pi 1 kHz (14x the rate loop) "
          "and rejects the back-EMF at constant speed", "Plant",
          min=0.0, max=1e5, origin="chosen"),
    Param("T_max", 2.06, "N.m", "Maximal motor torque (amplifier current limit times k_t)",
          "chosen: 10 A peak amplifier current times k_t", "Plant",
          min=1e-6, max=1e3, origin="chosen"),
    Param("J_a", 1.0, "kg.m2", "Antenna (telescope and turntable) inertia about the azimuth axis",
          "chosen: about 30 kg at 0.2 m radius of gyration; reflected through N_g it is "
          "comparable to one motor rotor (1.0/280^2 = 1.28e-5 kg m2)", "Plant",
          min=1e-6, max=1e6, origin="chosen"),
    Param("friction_viscous", 0.0, "N.m.s/rad", "Viscous friction at the antenna bearing",
          "chosen: 0, the paper's model, which left the test bed's friction out (Section IV); a study value "
          "is argued in docs/MODEL.md", "Plant", min=0.0, max=1e6, origin="chosen"),
    Param("friction_coulomb", 0.0, "N.m", "Coulomb (dry) friction at the antenna bearing; it also holds the "
          "antenna still up to this torque (stiction)",
          "chosen: 0, the paper's model; Section IV blames unmodelled friction for the test data's larger "
          "transients (Fig. 14); a study value is argued in docs/MODEL.md", "Plant", min=0.0, max=1e4,
          origin="chosen"),
    Param("backlash", 0.01 * DEG, "rad", "Total backlash gap of each pinion-bull gear mesh, at the antenna",
          "chosen: 36 arcsec, four encoder counts, so a gap is visible in the encoder", "Plant",
          display_unit="deg", min=0.0, max=1.0 * DEG, origin="chosen"),
    Param("k_g", 1.14e6, "N.m/rad", "Stiffness of one pinion-bull gear mesh, at the antenna",
          "chosen: puts the motor-antenna (locked-rotor) mode at 300 Hz, above the 100 Hz Nyquist "
          "frequency, so the rate loop sees the rigid gearbox of Section II.A", "Plant",
          min=1.0, max=1e12, origin="chosen"),
    Param("c_g", 121.0, "N.m.s/rad", "Damping of one pinion-bull gear mesh, at the antenna",
          "chosen: 10 % damping of the 300 Hz mesh mode", "Plant", min=0.0, max=1e9, origin="chosen"),
    Param("encoder_resolution", 0.0025 * DEG, "rad", "Encoder resolution (quantization step); 0 = ideal encoder",
          "Section IV (the 0.0025 deg overshoot is 'the value of the encoder resolution')", "Plant",
          display_unit="deg", min=0.0, max=1.0 * DEG),
    Param("substeps", 40, "1", "Sub-steps per 5 ms step while a mesh opens or closes",
          "chosen: 0.125 ms, 27 points per period of the 300 Hz mesh mode", "Plant",
          min=1, max=10000, kind="Integer", origin="chosen"),
    # ------------------------------------------------------------- RateLoop
    Param("k_rate", 1.2, "1", "Proportional rate-controller gain", "Table 2", "RateLoop", min=0.0, max=100.0),
    Param("k_rp", 1.475, "N.m.s/rad", "Rate-feedback gain: total motor torque per antenna rad/s of measured rate, "
          "over k_rate", "calibrated: rate-loop bandwidth 70 Hz, Fig. 11 / Table 3 (see REPORT.md for its "
          "sensitivity)", "RateLoop", min=0.0, max=1e4, origin="calibrated"),
    # --------------------------------------------------- PositionController
    Param("k_p", 8.0, "1/s", "Proportional gain of the PI position controller", "Table 2", "PositionController",
          min=0.0, max=1e3),
    Param("k_i", 8.0, "1/s2", "Integral gain of the PI position controller", "Table 2", "PositionController",
          min=0.0, max=1e4),
    Param("e_i_max", 0.5 * DEG, "rad.s", "Limit of the integral of the position error",
          "Table 2 (0.5 deg s; the text's 'deg/s' is a misprint)", "PositionController",
          display_unit="deg.s", min=0.0, max=100.0 * DEG),
    Param("k_ff", 1.0, "1", "Feedforward gain of the command rate", "Section II.C", "PositionController",
          min=0.0, max=10.0),
    Param("tau_ff", 0.0, "s", "Time constant of a first-order low-pass on the feedforward rate; 0 = none",
          "Section II.C: the feedforward 'feeds the command rate directly' (0). The study value 11 ms is "
          "calibrated to Fig. 12's 16 Hz in the small-signal limit (docs/MODEL.md, REPORT.md)",
          "PositionController", min=0.0, max=10.0),
    Param("v_max", 1.4 * DEG, "rad/s", "Rate limit", "Table 2", "PositionController",
          display_unit="deg/s", min=1e-9, max=100.0 * DEG),
    Param("a_max", 1.4 * DEG, "rad/s2", "Acceleration limit", "Table 2", "PositionController",
          display_unit="deg/s2", min=1e-9, max=1000.0 * DEG),
    Param("cpp_enabled", True, "", "Command preprocessor on (true) or bypassed (false)", "Section II.D",
          "PositionController", kind="Boolean"),
    Param("anti_windup", False, "", "Conditional integration: the integral also stops while a limiter holds the "
          "output back (true), or only Table 2's clamp at e_i_max bounds it (false, the paper's controller)",
          "chosen: false, the paper's PI of Fig. 7; with the CPP it neither overshoots nor limit-cycles "
          "(docs/MODEL.md)", "PositionController", kind="Boolean", origin="chosen"),
    Param("e_o", 0.01 * DEG, "rad", "CPP error threshold, Eq. (4)", "Eq. (4)", "PositionController",
          display_unit="deg", min=0.0, max=100.0 * DEG),
    Param("k_o", 1.0, "1/s", "CPP gain for |e| >= e_o, Eq. (4)", "Eq. (4)", "PositionController",
          min=1e-6, max=1e3),
    Param("k_v", 5.0, "1/s", "CPP gain for |e| < e_o, Eq. (4)", "Eq. (4)", "PositionController",
          min=1e-6, max=1e3),
    # -------------------------------------------------------------- Backlash
    Param("mode", 1, "1", "Countertorque mode: 1 = constant (Fig. 9a), 2 = load-dependent (Fig. 9b, Eqs. 8-10)",
          "Section II.E", "Backlash", min=1, max=2, kind="Integer"),
    Param("countertorque_ratio", 0.05, "1", "Countertorque 2 dT between the drives, as a fraction of T_max",
          "Section II.E (0.05, up to 0.15)", "Backlash", min=0.0, max=0.15),
    Param("T_max", 2.06, "N.m", "Maximal motor torque; loads of Eqs. (9)-(10) are percent of it",
          "chosen: as Plant.T_max", "Backlash", min=1e-6, max=1e3, origin="chosen"),
    Param("theta_1", 5.0, "%", "Load below which the full countertorque acts, Eqs. (8)-(10)",
          "chosen: twice the small-load countertorque of each drive (2.5 %)", "Backlash",
          min=0.0, max=100.0, origin="chosen"),
    Param("theta_2", 10.0, "%", "Load above which the countertorque is zero, Eqs. (8)-(10)",
          "chosen: 2 theta_1, a ramp as wide as the flat part", "Backlash",
          min=0.0, max=100.0, origin="chosen"),
    Param("filter_corner", 1.0, "rad/s", "Corner of the load low-pass filter, Eq. (5)",
          "Eq. (5) F(s) = 1/(s+1); Eqs. (6)-(7) are its exact discretization (the text's '1 Hz' "
          "does not match Eq. 5)", "Backlash", min=1e-6, max=1e4),
    # ------------------------------------------------------------------ Wind (issue 12; docs/LQG.md)
    Param("mean_speed", 10.0, "m/s", "Mean wind speed V at the antenna",
          "chosen: 10 m/s, a fresh breeze; docs/LQG.md also runs 5 and 20 m/s", "Wind",
          min=0.0, max=50.0, origin="chosen"),
    Param("turbulence_intensity", math.sqrt(6.0 * 0.005), "1", "Turbulence intensity sigma_v / V of the gusts",
          "chosen: sqrt(6 kappa) = 0.173, the Davenport spectrum's variance 6 kappa V^2 with the surface drag "
          "coefficient kappa = 0.005 that Davenport gives for open country", "Wind",
          min=0.0, max=1.0, origin="chosen"),
    Param("length_scale", 1200.0, "m", "Length scale L of the Davenport spectrum (x = L f / V)",
          "chosen: Davenport's 1200 m", "Wind", min=1.0, max=1e5, origin="chosen"),
    Param("air_density", 1.225, "kg/m3", "Air density rho",
          "chosen: the standard atmosphere at sea level, 15 C", "Wind", min=0.01, max=2.0, origin="chosen"),
    Param("size", 0.6, "m", "Size D of the rotating assembly: the torque acts on the area pi D^2/4 with the "
          "moment arm D (the dish convention of antenna wind torques)",
          "chosen: telescope and platform about 0.6 m across, the size that a 30 kg assembly with a 0.2 m radius "
          "of gyration (J_a = 1 kg m2) has (docs/LQG.md)", "Wind", min=0.01, max=100.0, origin="chosen"),
    Param("torque_coefficient", 0.1, "1", "Azimuth wind-torque coefficient C_T: "
          "T = C_T (rho/2) (pi D^2/4) D (V + v)|V + v|",
          "chosen: a drag coefficient of about 1 on a bluff body whose centre of pressure lies a tenth of its "
          "size off the azimuth axis (docs/LQG.md); its sign sets the torque's direction", "Wind",
          min=-2.0, max=2.0, origin="chosen"),
    Param("f_min", 0.001, "Hz", "Lowest frequency of the generated gusts",
          "chosen: below it lies 0.5 % of the Davenport variance at 10 m/s (x = 0.12), 2 % at 5 m/s; slower gusts act as a "
          "steady wind", "Wind", min=1e-6, max=100.0, origin="chosen"),
    Param("f_max", 50.0, "Hz", "Highest frequency of the generated gusts (at most the 100 Hz Nyquist frequency)",
          "chosen: half the Nyquist frequency of the 5 ms sample; the spatial averaging over the assembly, which "
          "would attenuate gusts shorter than it, is not modelled (docs/LQG.md)", "Wind",
          min=1e-6, max=100.0, origin="chosen"),
    Param("components", 200, "1", "Number of sinusoids summed (one per bin of equal width in log f)",
          "chosen: 43 per decade from f_min to f_max, about four in each 1/3-octave band",
          "Wind", min=1, max=5000, kind="Integer", origin="chosen"),
    Param("seed", 1, "1", "Seed of the random frequencies and phases (the same seed gives the same gusts, bit "
          "for bit)", "chosen: 1; docs/LQG.md runs seeds 1 to 5", "Wind",
          min=0, max=2147483647, kind="Integer", origin="chosen"),
    # ---------------------------------------------------- LQGDesign (build time: components/design/lqg_design.py)
    Param("rate_weight", 13.78209, "s2/rad2", "LQR weight Q on the rate (antenna rad/s) of the design model",
          "calibrated: the LQR gain is then the paper's proportional rate gain k_rate k_rp = 1.77 N m s/rad (to "
          "1e-7): the paper's rate controller is an LQG controller whose proportional part the test bed used "
          "(Section II.A.3); Q/R = K (1 - a p) / (b p), p = a - b K (lqg_design.weight_ratio_for_gain)",
          "LQGDesign", min=0.0, max=1e12, origin="calibrated"),
    Param("torque_weight", 1.0, "1/N2.m2", "LQR weight R on the torque command (total motor torque, N m)",
          "chosen: 1; only the ratio Q/R sets the LQR gain", "LQGDesign", min=1e-12, max=1e12, origin="chosen"),
    Param("tacho_resolution", 0.0025 * DEG, "rad", "Resolution of the motor-shaft sensor the rate feedback is "
          "formed from, at the motor shaft; its quantization, differenced over one sample and divided by N_g, is "
          "the rate measurement noise of the Kalman filter",
          "chosen: the antenna encoder's 0.0025 deg (Section IV); a 17-bit motor encoder has 0.0027 deg",
          "LQGDesign", display_unit="deg", min=1e-12, max=1.0 * DEG, origin="chosen"),
    Param("design_wind_speed", 6.0, "m/s", "Mean wind speed of the Wind model whose 5 ms torque increments set "
          "the process noise of the disturbance state (and so the Kalman filter's speed)",
          "chosen: 6 m/s, the strongest design wind for which the gain margin at the plant input is no smaller "
          "than the proportional loop's; a faster filter rejects gusts better with less margin (docs/LQG.md)",
          "LQGDesign", min=0.0, max=50.0, origin="chosen"),
]

def _derived():
    """Values derived from others of the table (declared here, computed from those)."""
    plant = {p.name: p.value for p in _PARAMS if p.component == "Plant"}
    d_drive = 2.0 * plant["d_m"] * plant["N_g"] + plant["friction_viscous"] / plant["N_g"]
    at = next(i for i, p in enumerate(_PARAMS) if (p.component, p.name) == ("RateLoop", "k_rp")) + 1
    _PARAMS.insert(at, Param(
        "d_drive", d_drive, "N.m.s/rad", "Viscous damping of the drive that the rate command path makes up for "
        "(total motor torque per antenna rad/s): k_rc = k_rp + d_drive / k_rate",
        "chosen: derived from the motors' damping d_m (Table 2) through N_g, 2 d_m N_g, plus "
        "Plant.friction_viscous / N_g, so that the rate loop's static gain is 1 (change it with those)", "RateLoop", min=0.0, max=1e4, origin="chosen"))
    backlash = {p.name: p.value for p in _PARAMS if p.component == "Backlash"}
    limit = 2.0 * plant["T_max"] - backlash["countertorque_ratio"] * plant["T_max"]
    _PARAMS.append(Param(
        "torque_limit", limit, "N.m", "Limit of the total torque command (motor side); the estimator is told the "
        "limited torque", "chosen: derived, 2 Plant.T_max - Backlash.countertorque_ratio Plant.T_max, the largest "
        "total command for which neither drive, given its half and the countertorque, asks its amplifier for more "
        "than T_max", "LQGRateLoop", min=0.0, max=1e4, origin="chosen"))


_derived()

COMPONENTS = ("Plant", "RateLoop", "PositionController", "Backlash")
"""The components of the default system (fmus/testbed.ssp)."""

EXTRA_COMPONENTS = ("Wind", "LQGRateLoop", "LQGDesign")
"""Issue 12: the Wind and LQGRateLoop FMUs, outside the default system, and the LQG's design
weights, which components/fmu/build.py turns into the LQGRateLoop FMU's design (docs/LQG.md)."""

PARAMETERS = {}
for _p in _PARAMS:
    PARAMETERS.setdefault(_p.component, {})[_p.name] = _p
del _p


class ParameterError(ValueError):
    """A parameter name or value that the model does not accept."""


def defaults(component):
    """Default values (SI) of one component's parameters, by name."""
    return {name: p.value for name, p in table(component).items()}


def with_defaults(component, overrides):
    """The component's default values (SI) with ``overrides`` applied.

    Raises ParameterError naming unknown parameters and the allowed ones.
    """
    values = defaults(component)
    unknown = set(overrides) - set(values)
    if unknown:
        raise ParameterError(
            f"unknown {component} parameter(s) {sorted(unknown)}; allowed: {', '.join(values)}")
    values.update(overrides)
    return values


def table(component):
    """The parameter entries of one component, by name."""
    try:
        return PARAMETERS[component]
    except KeyError:
        raise ParameterError(
            f"unknown component {component!r}; allowed: {', '.join(COMPONENTS + EXTRA_COMPONENTS)}") from None


def check(component, name, value):
    """Check one value (SI) against the table; return it converted to its kind.

    Raises ParameterError naming the value and what is allowed.
    """
    params = table(component)
    if name not in params:
        raise ParameterError(
            f"unknown parameter {name!r} of {component}; allowed: {', '.join(params)}")
    p = params[name]
    if p.kind == "Boolean":
        if isinstance(value, str):
            low = value.strip().lower()
            if low in ("1", "true", "yes", "on"):
                return True
            if low in ("0", "false", "no", "off"):
                return False
        elif isinstance(value, bool) or (isinstance(value, (int, float)) and value in (0, 1)):
            return bool(value)
        raise ParameterError(f"{component}.{name} = {value!r} is not a Boolean; allowed: true, false (or 1, 0)")
    if isinstance(value, bool):          # float(True) is 1.0: a Boolean where a number belongs is a mistake
        raise ParameterError(f"{component}.{name} = {value!r} is a Boolean, not a number; allowed: a number "
                             f"({p.kind})")
    try:
        x = number(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{component}.{name} = {value!r} is not a number") from None
    if not math.isfinite(x):
        raise ParameterError(f"{component}.{name} = {value!r} is not finite")
    if p.kind == "Integer":
        if x != int(x):
            raise ParameterError(f"{component}.{name} = {value!r} is not an integer")
        x = int(x)
    if not (p.min <= x <= p.max):
        shown = (lambda v: str(int(v))) if p.kind == "Integer" else \
            (lambda v: f"{to_display(v, p.unit, p.display_unit):g}")
        unit = p.display_unit or p.unit
        raise ParameterError(
            f"{component}.{name} = {shown(x)} {unit} is out of range; allowed: "
            f"{shown(p.min)} to {shown(p.max)} {unit}")
    return x


# ------------------------------------------------------------------ targets
TABLE3 = [
    # (key, quantity, unit, paper value)
    ("rate_loop_bandwidth", "Rate-loop bandwidth", "Hz", 70.0),
    ("position_loop_bandwidth_ff", "Position-loop bandwidth with feedforward", "Hz", 16.0),
    ("position_loop_bandwidth_ff_small", "Position-loop bandwidth with feedforward, small signal", "Hz", 16.0),
    ("position_loop_bandwidth_noff", "Position-loop bandwidth without feedforward", "Hz", 1.6),
    ("settling_time", "Position-loop settling time, 20-mdeg step", "s", 0.7),
    ("settling_time_kv", "Position-loop settling time, 20-mdeg step, CPP gain k_v throughout", "s", 0.7),
    ("steady_state_error_5", "Steady-state servo error, 5 mdeg/s rate offset", "mdeg", 0.0),
    ("steady_state_error_100", "Steady-state servo error, 100 mdeg/s rate offset", "mdeg", 0.0),
]
"""Table 3 and the captions of Figs. 11-12: what the project reproduces. Two figures are
measured under two readings each (the bandwidth with feedforward at the sine amplitude
where the acceleration limit acts and in the small-signal limit; the settling time with
Eq. (4) as printed and with the CPP gain k_v throughout); both rows carry the paper's figure."""

PAPER = {key: value for key, _, _, value in TABLE3}
"""The paper's figures by key, e.g. ``PAPER["rate_loop_bandwidth"]`` = 70 Hz."""

TEST_OVERSHOOT = 0.0025 * DEG
"""rad: the overshoot of the 20-mdeg step in the test data (Section IV: "the value of the encoder
resolution", which "could be the result of dry friction"); the paper's simulation shows none."""

FEEDFORWARD_FILTER_16HZ = 0.011
"""s: the ``PositionController.tau_ff`` calibrated (not predicted) so that the small-signal
bandwidth with feedforward is Fig. 12's 16 Hz: 16.1 Hz (REPORT.md, docs/MODEL.md). A study
value; the default is the paper's direct feedforward (0)."""

JACOBI_STABLE = {"RateLoop.k_rate": 0.3, "PositionController.anti_windup": True}
"""A parameter set under which the loop is stable with Jacobi coupling (see docs/COUPLING.md):
a rate gain the delayed loop tolerates, and conditional integration, without which the slower
rate loop's lag in a slew winds the paper's integrator up into a limit cycle."""


JACOBI_STABLE_LQG = {"LQGDesign.design_wind_speed": 1.3}
"""The LQG's design for Jacobi masters (docs/LQG.md): the design wind for which the Jacobi-coupled LQG rate
loop decays fastest (spectral radius 0.82; orchestrator.studies.lqg_reproduce.jacobi_rate_loop), a slower Kalman
filter than the default's 6 m/s, whose Jacobi-coupled loop is unstable (1.33). A build-time value, not a
parameter of a package: the LQGRateLoop FMU carries it (python -m antenna_testbed.orchestrator.engine.system
fmus/testbed-lqg.ssp COPY.ssp --design LQGDesign.design_wind_speed=1.3). The LQR gain stays the paper's."""


def by_component(flat):
    """``{"RateLoop.k_rate": 0.3, ...}`` -> ``{"RateLoop": {"k_rate": 0.3}, ...}``."""
    out = {}
    for key, value in flat.items():
        comp, name = key.split(".", 1)
        out.setdefault(comp, {})[name] = value
    return out


def set_options(flat):
    """``{"RateLoop.k_rate": 0.3, "PositionController.anti_windup": True}`` as the command line's
    ``--set RateLoop.k_rate=0.3 --set PositionController.anti_windup=true``."""
    def text(value):
        return str(value).lower() if isinstance(value, bool) else f"{value:g}"
    return " ".join(f"--set {key}={text(value)}" for key, value in flat.items())


def markdown(components=COMPONENTS):
    lines = ["| component | name | value | unit | origin | description | source |",
             "|---|---|---|---|---|---|---|"]
    for p in [p for c in components for p in PARAMETERS[c].values()]:
        unit = p.display_unit or p.unit
        cells = [p.component, f"`{p.name}`", f"{p.display_value():.6g}", unit, p.origin, p.description, p.source]
        lines.append("| " + " | ".join(str(c).replace("|", "\\|") for c in cells) + " |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    if "--markdown" in sys.argv[1:]:
        sys.stdout.write(markdown())
        sys.stdout.write("\n## Outside the default system: the wind and the LQG rate controller (docs/LQG.md)\n\n"
                         "`LQGDesign` is not an FMU: components/fmu/build.py computes the LQGRateLoop FMU's design from "
                         "these values at build time.\n\n")
        sys.stdout.write(markdown(EXTRA_COMPONENTS))
    else:
        for p in _PARAMS:
            print(f"{p.component}.{p.name} = {p.display_value():g} {p.display_unit or p.unit}")
