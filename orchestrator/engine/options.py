"""Command-line values shared by the commands: parameter overrides and run guards.

``parse_sets`` reads ``COMPONENT.PARAM=VALUE`` items in the unit ``testbed list`` shows
(degrees for angles) into SI values checked against the parameter table.
"""

import argparse
import math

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


def parse_sets(items):
    """``["Plant.encoder_resolution=0", ...]`` (display units) -> {component: {name: SI value}}."""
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
        p = table[name]
        value = raw
        if p.kind == "Real":
            try:
                value = parameters.number(raw)
            except ValueError:
                raise UsageError(f"--set {item!r}: {raw!r} is not a number") from None
            if not math.isfinite(value):
                raise UsageError(f"--set {item!r}: {raw!r} is not finite")
            value = from_display(value, p.unit, p.display_unit)
        out.setdefault(comp, {})[name] = parameters.check(comp, name, value)
    return out


def guards_for(params):
    """Outputs that a stable loop keeps within bounds: 10x the rate limit on the antenna rate."""
    v_max = params.get("PositionController", {}).get("v_max", parameters.defaults("PositionController")["v_max"])
    return {"Plant.antenna_rate": 10.0 * v_max}


