"""How values are shown at the edges: one home for the commands and the result files.

- an FMU variable's display unit (``variable_units``): the unit and display unit its
  modelDescription declares, with the factor and offset between them (FMI 2.0, 2.2.2);
- a parameter value in the unit ``testbed list`` shows (``components.cores.parameters.to_display``
  and ``from_display``, degrees for angles, through ``components.cores.units``);
- help text as plain text (``plain``): the docstrings the commands print carry Python's
  double-backquote markup, which a terminal shows as it is.
"""

import re

from antenna_testbed.components.cores.parameters import from_display, to_display

__all__ = ["from_display", "plain", "to_display", "variable_units"]


def variable_units(unit_definitions, variable):
    """(unit, display unit, factor, offset) of a Real variable of an fmpy ModelDescription, with
    ``unit_definitions`` its ``{name: Unit}``: display value = factor * value + offset."""
    unit = variable.unit or (variable.declaredType.unit if variable.declaredType is not None else None) or ""
    disp, factor, offset = unit, 1.0, 0.0
    u = unit_definitions.get(unit)
    if variable.displayUnit and u is not None:
        for d in u.displayUnits:
            if d.name == variable.displayUnit:
                disp, factor, offset = d.name, d.factor, d.offset
    return unit, disp, factor, offset


_LITERAL = re.compile(r"``([^`]+)``")


def plain(text):
    """``text`` with ``literal`` markup shown as 'literal'."""
    return _LITERAL.sub(r"'\1'", text or "")
