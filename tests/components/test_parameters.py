"""components.cores.parameters: the one table of numbers, and its checks."""

import re
from pathlib import Path

import math

import pytest

from antenna_testbed.components.cores import parameters as P
from antenna_testbed.components.cores.parameters import ParameterError, check, defaults, table
from antenna_testbed.components.cores.units import DEG


# ------------------------------------------------------------------ values from the paper
@pytest.mark.parametrize("component, name, value", [
    # Table 2 (motor GMBM60100-29), SI
    ("Plant", "R_a", 2.5),
    ("Plant", "L_a", 0.00737),
    ("Plant", "J_m", 1.14e-5),
    ("Plant", "d_m", 4.52e-6),
    ("Plant", "N_g", 280.0),
    ("Plant", "k_t", 0.206),
    ("RateLoop", "k_rate", 1.2),
    ("PositionController", "k_p", 8.0),
    ("PositionController", "k_i", 8.0),
    ("PositionController", "v_max", 1.4 * DEG),      # 1.4 deg/s
    ("PositionController", "a_max", 1.4 * DEG),      # 1.4 deg/s^2
    ("PositionController", "e_i_max", 0.5 * DEG),    # 0.5 deg s
    # Section II.C: k_ff = 1; Eq. (4): e_o = 0.01 deg, k_o = 1, k_v = 5
    ("PositionController", "k_ff", 1.0),
    ("PositionController", "e_o", 0.01 * DEG),
    ("PositionController", "k_o", 1.0),
    ("PositionController", "k_v", 5.0),
    # Section II.E: 2 dT = 0.05 T_max; Eq. (5): F(s) = 1/(s + 1)
    ("Backlash", "countertorque_ratio", 0.05),
    ("Backlash", "filter_corner", 1.0),
    # Section IV: the encoder resolution 0.0025 deg
    ("Plant", "encoder_resolution", 0.0025 * DEG),
])
def test_paper_values(component, name, value):
    assert defaults(component)[name] == pytest.approx(value, rel=1e-15)


def test_sample_time_is_5_ms():
    # Section II.A: "The sampling time is dt = 0.005 s"
    assert P.SAMPLE_TIME == 0.005


def test_table3_targets():
    targets = {key: value for key, _, _, value in P.TABLE3}
    assert targets == {
        "rate_loop_bandwidth": 70.0,            # Table 3, Fig. 11
        "position_loop_bandwidth_ff": 16.0,     # Table 3, Fig. 12
        "position_loop_bandwidth_ff_small": 16.0,   # the same figure, read in the small-signal limit
        "position_loop_bandwidth_noff": 1.6,    # Fig. 12 caption
        "settling_time": 0.7,                   # Table 3, Fig. 13a
        "settling_time_kv": 0.7,                # the same figure, Eq. (4) read with k_v throughout
        "steady_state_error_5": 0.0,            # Table 3, Fig. 14a
        "steady_state_error_100": 0.0,          # Table 3, Fig. 14b
    }


def test_every_default_passes_its_own_check():
    for component in P.COMPONENTS:
        for name, p in table(component).items():
            assert check(component, name, p.value) == p.value, f"{component}.{name}"


def test_every_entry_is_documented():
    for component in P.COMPONENTS:
        for name, p in table(component).items():
            assert p.description, f"{component}.{name} has no description"
            assert p.source, f"{component}.{name} has no source"
            assert p.origin in ("paper", "chosen", "calibrated"), f"{component}.{name}: {p.origin}"
            assert p.kind in ("Real", "Integer", "Boolean"), f"{component}.{name}: {p.kind}"
            if p.kind != "Boolean":
                assert p.unit, f"{component}.{name} has no unit (dimensionless is '1')"
            # a number the paper does not give says so, with its reason, in its source
            if p.origin != "paper":
                assert p.source.startswith(p.origin + ":"), f"{component}.{name}: {p.source!r}"


def test_shared_values_agree():
    # the backlash loads are percent of the same T_max the plant's amplifier limits to
    assert defaults("Backlash")["T_max"] == defaults("Plant")["T_max"]


def test_display_units_are_degrees_for_angles():
    v = table("PositionController")["v_max"]
    assert v.display_unit == "deg/s"
    assert v.display_value() == pytest.approx(1.4, rel=1e-15)
    assert table("PositionController")["e_i_max"].display_value() == pytest.approx(0.5, rel=1e-15)
    assert P.from_display(1.4, v.unit, v.display_unit) == pytest.approx(v.value, rel=1e-15)
    # a quantity with no display unit is shown as it is
    assert table("Plant")["R_a"].display_value() == 2.5


# ------------------------------------------------------------------ check()
def test_check_rejects_unknown_name_and_lists_allowed():
    with pytest.raises(ParameterError) as info:
        check("PositionController", "kp", 8.0)
    msg = str(info.value)
    assert "unknown parameter 'kp'" in msg
    assert "allowed: " in msg
    for name in table("PositionController"):
        assert name in msg
    assert isinstance(info.value, ValueError)


def test_check_rejects_unknown_component():
    with pytest.raises(ParameterError, match=r"unknown component 'Amplifier'; allowed: Plant, RateLoop, "
                                             r"PositionController, Backlash"):
        check("Amplifier", "k_p", 1.0)


@pytest.mark.parametrize("value", ["eight", None, [8.0], object()])
def test_check_rejects_non_numeric(value):
    with pytest.raises(ParameterError, match=r"PositionController\.k_p = .* is not a number"):
        check("PositionController", "k_p", value)


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf, "nan", "inf"])
def test_check_rejects_non_finite(value):
    with pytest.raises(ParameterError, match=r"PositionController\.k_p = .* is not finite"):
        check("PositionController", "k_p", value)


def test_check_range_message_is_in_display_units():
    # 2 rad/s = 114.6 deg/s; the table allows up to 100 deg/s
    with pytest.raises(ParameterError) as info:
        check("PositionController", "v_max", 2.0)
    msg = str(info.value)
    assert "v_max = 114.592 deg/s is out of range" in msg
    assert "to 100 deg/s" in msg
    with pytest.raises(ParameterError, match=r"e_i_max = -57\.2958 deg\.s is out of range; allowed: 0 to 100 deg\.s"):
        check("PositionController", "e_i_max", -1.0)
    with pytest.raises(ParameterError, match=r"countertorque_ratio = 0\.2 1 is out of range; allowed: 0 to 0\.15"):
        check("Backlash", "countertorque_ratio", 0.2)   # Section II.E: "up to 0.15 T_max"
    # the edges of the range are allowed
    assert check("Backlash", "countertorque_ratio", 0.15) == 0.15
    assert check("PositionController", "v_max", 100 * DEG) == 100 * DEG


def test_check_converts_numbers_and_integers():
    assert check("PositionController", "k_p", "8") == 8.0
    assert isinstance(check("PositionController", "k_p", 8), float)
    n = check("Plant", "substeps", 40.0)
    assert n == 40 and isinstance(n, int)
    assert check("Backlash", "mode", "2") == 2
    with pytest.raises(ParameterError, match=r"Plant\.substeps = 40\.5 is not an integer"):
        check("Plant", "substeps", 40.5)
    with pytest.raises(ParameterError, match=r"Backlash\.mode = 3 1 is out of range; allowed: 1 to 2"):
        check("Backlash", "mode", 3)


@pytest.mark.parametrize("value, expected", [
    (True, True), (False, False), (1, True), (0, False),
    ("true", True), ("yes", True), ("on", True), ("1", True), (" True ", True),
    ("false", False), ("no", False), ("off", False), ("0", False),
])
def test_check_converts_booleans(value, expected):
    result = check("PositionController", "cpp_enabled", value)
    assert result is expected


def test_check_rejects_boolean_words_it_does_not_know():
    with pytest.raises(ParameterError, match=r"cpp_enabled = 'maybe' is not a Boolean; allowed: true, false"):
        check("PositionController", "cpp_enabled", "maybe")


def test_check_rejects_nan_as_boolean():
    with pytest.raises(ParameterError):
        check("PositionController", "cpp_enabled", math.nan)


# ------------------------------------------------------------------ markdown()
def _markdown_rows():
    lines = P.markdown().splitlines()
    return lines[0], lines[1], lines[2:]


def test_markdown_has_one_row_per_parameter():
    header, rule, rows = _markdown_rows()
    assert header == "| component | name | value | unit | origin | description | source |"
    assert set(rule) <= set("|-")
    entries = [(c, n) for c in P.COMPONENTS for n in table(c)]
    assert len(rows) == len(entries)
    seen = set()
    for row in rows:
        cells = [c.strip() for c in row.split("|")[1:-1]]
        seen.add((cells[0], cells[1].strip("`")))
    assert seen == set(entries)
    # values are shown in the display unit
    v_row = next(r for r in rows if "`v_max`" in r)
    assert "| 1.4 | deg/s |" in v_row


def test_markdown_rows_have_seven_cells():
    header, _, rows = _markdown_rows()
    cells = lambda row: len(re.findall(r"(?<!\\)\|", row))  # an escaped \| is text, not a cell border
    bad = [row for row in rows if cells(row) != cells(header)]
    assert bad == []


def test_committed_parameter_table_is_up_to_date():
    committed = (Path(__file__).resolve().parents[2] / "docs" / "PARAMETERS.md").read_text()
    assert P.markdown() in committed, "regenerate: python -m antenna_testbed.components.cores.parameters --markdown > docs/PARAMETERS.md"
