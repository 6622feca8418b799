"""The part of pythonfmu that the slaves run on.

In this checkout these names come from the installed pythonfmu. Inside an FMU this
module is replaced by a copy of the same pythonfmu modules, a subpackage of the FMU's
own package (``components.fmu.build``), so that an FMU runs the pythonfmu it was built
with and never the host's: the lines below are rewritten to relative imports there.
"""

from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.enums import Fmi2Causality, Fmi2Status, Fmi2Variability
from pythonfmu.fmi2slave import Fmi2Slave
from pythonfmu.variables import Boolean, Integer, Real

RUNTIME_MODULES = ("__init__", "_version", "default_experiment", "enums", "fmi2slave", "logmsg", "variables")
"""The pythonfmu modules an FMU carries (``__init__`` is this module, rewritten)."""

__all__ = ["Boolean", "DefaultExperiment", "Fmi2Causality", "Fmi2Slave", "Fmi2Status", "Fmi2Variability",
           "Integer", "Real"]
