"""Command-line values shared by the commands: parameter overrides and run guards.

``parse_sets`` reads ``COMPONENT.PARAM=VALUE`` items in the unit ``testbed list`` shows
(degrees for angles) into SI values checked against the parameter table.
"""

import argparse
import math
import re

from antenna_testbed.components.cores import parameters
from antenna_testbed.components.cores.parameters import COMPONENTS, EXTRA_COMPONENTS, from_display
from antenna_testbed.orchestrator.engine.errors import UsageError


def seconds(text):
    """An option's number of seconds as people type it (argparse ``type``): ``parameters.number``,
    which refuses Python's own literal forms (``1_0``) that ``float`` takes."""
    try:
        return parameters.number(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of seconds") from None


def whole(text):
    """An option's whole number (argparse ``type``): digits, not ``1_0``."""
    if not text.strip().lstrip("+-").isdigit():
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number")
    return int(text)


UNIT_TEXT = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*([A-Za-z\u00b0][\w /*^.\u00b0-]*?)?\s*$")
"""A number, then perhaps a unit that begins with a letter: '0.8 deg/s', '2e-3 rad', '12 N m'."""


def _pint_unit(unit):
    """A unit of the table as pint spells it: 'deg/s2' -> 'degree/second**2', 'N m' -> 'newton*meter'."""
    words = {"deg": "degree", "rad": "radian", "s": "second", "N": "newton", "m": "meter", "A": "ampere",
             "V": "volt", "kg": "kilogram", "Hz": "hertz", "Ohm": "ohm", "H": "henry", "1": "dimensionless"}
    text = re.sub(r"([A-Za-z]+)2\b", r"\1**2", unit.replace(" ", "*"))
    return re.sub(r"[A-Za-z]+", lambda m: words.get(m.group(0), m.group(0)), text)


def _same(unit):
    """A unit as written, with its products spelt one way: 'N m', 'N*m' and 'N.m' are 'N.m'."""
    return re.sub(r"\s*[.*\u00b7]\s*|\s+", ".", unit.strip())


def value_of(comp, name, value):
    """A parameter value as a user gives it -> its SI value, checked against the table.

    One convention everywhere (``--set``, the API, sweeps, command files): a bare number is in the
    unit ``testbed list`` shows (degrees for angles: ``v_max`` 0.8 is 0.8 deg/s); a text with a
    unit (``"0.8 deg/s"``, ``"0.01396 rad/s"``) is in that unit, which must be the parameter's
    display unit or its SI unit; a quantity of pint (anything with ``.to`` and ``.magnitude``)
    is converted by pint. ParameterError (or UsageError) names what is wrong."""
    p = parameters.table(comp).get(name)
    if p is None:
        return parameters.check(comp, name, value)          # its refusal names what is allowed
    shown = p.display_unit or p.unit
    if p.kind != "Real" or isinstance(value, bool):
        return parameters.check(comp, name, value)
    if hasattr(value, "to") and hasattr(value, "magnitude"):          # a pint Quantity
        try:
            magnitude = value.to(_pint_unit(shown)).magnitude
        except Exception as err:            # pint's DimensionalityError, UndefinedUnitError
            raise UsageError(f"{comp}.{name} = {value!s}: {type(err).__name__}: {' '.join(str(err).split())}; "
                             f"allowed: a quantity in {shown}") from None
        return parameters.check(comp, name, from_display(float(magnitude), p.unit, p.display_unit))
    if isinstance(value, str):
        m = UNIT_TEXT.match(value)
        if m and m.group(2):
            unit = _same(m.group(2))
            if unit == _same(p.unit):
                return parameters.check(comp, name, parameters.number(m.group(1)))
            if unit == _same(shown):
                return parameters.check(comp, name, from_display(parameters.number(m.group(1)), p.unit,
                                                                 p.display_unit))
            allowed = " or ".join(dict.fromkeys(u for u in (shown, p.unit) if u))
            raise UsageError(f"{comp}.{name} = {value!r}: the unit {unit!r} is not allowed; allowed: {allowed} "
                             f"(or a number alone, in {shown or 'its unit'})")
        try:
            number = parameters.number(value)
        except ValueError:
            raise UsageError(f"{comp}.{name} = {value!r} is not a number") from None
        if not math.isfinite(number):
            raise UsageError(f"{comp}.{name} = {value!r} is not finite")
        value = number
    try:
        x = float(value)
    except (TypeError, ValueError):
        return parameters.check(comp, name, value)
    if not math.isfinite(x):
        return parameters.check(comp, name, x)
    return parameters.check(comp, name, from_display(x, p.unit, p.display_unit))


def parse_sets(items, si=True):
    """``["Plant.encoder_resolution=0", "PositionController.v_max=0.8 deg/s", ...]`` -> {component:
    {name: SI value}}: each value as ``value_of`` reads it (a bare number in the unit testbed list
    shows). ``si=False``: the values as given, checked, for a reader that reads them the same way
    (the API's ``params``)."""
    out = {}
    for item in items or []:
        if "=" not in item or "." not in item.split("=", 1)[0]:
            raise UsageError(f"--set {item!r}: expected COMPONENT.PARAM=VALUE, e.g. RateLoop.k_rate=0.3")
        key, raw = item.split("=", 1)
        comp, name = key.split(".", 1)
        if comp not in COMPONENTS + EXTRA_COMPONENTS:
            raise UsageError(f"--set {item!r}: unknown component {comp!r}; allowed: "
                             f"{', '.join(COMPONENTS + EXTRA_COMPONENTS)} (those of the package that runs)")
        table = parameters.table(comp)
        if name not in table:
            raise UsageError(f"--set {item!r}: unknown parameter {name!r} of {comp}; allowed: {', '.join(table)}")
        try:
            si_value = value_of(comp, name, raw)
            out.setdefault(comp, {})[name] = si_value if si else raw
        except UsageError as err:
            raise UsageError(f"--set {item!r}: {err}") from None
    return out


def guards_for(params):
    """Outputs that a stable loop keeps within bounds: 10x the rate limit on the antenna rate."""
    v_max = params.get("PositionController", {}).get("v_max", parameters.defaults("PositionController")["v_max"])
    return {"Plant.antenna_rate": 10.0 * v_max}


