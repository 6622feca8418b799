"""Every error the orchestrator reports to a user, in one hierarchy; the CLI only presents them.

Each message names the bad input, its value and what is allowed, in one line.

    TestbedError                  anything the user can act on (the CLI prints it, exit 2)
    ├── UsageError                a command-line option or argument
    ├── InputFileError            a command file, a sweep specification, a parameter file
    ├── SystemFileError           a system package (SSP) or an FMU file in it
    ├── ExportError               a results folder or file that cannot be written
    └── MasterError               a co-simulation that cannot be set up or go on
        └── RunStopped            a run that stopped before its stop time; ``result`` holds
            ├── DivergenceError   every sample up to the stop (what a sink was given
            ├── FmuRefused        otherwise)
            └── CallTimeout       an FMI call past the run's call time limit

``components.cores.parameters.ParameterError`` (a parameter name or value the table refuses)
and ``components.fmu.build.BuildError`` live with the components, which know no
orchestrator; the CLI presents them as these. ``Interrupted`` (Ctrl-C, SIGTERM) is a
KeyboardInterrupt, not an error.
"""

import math
import signal


class TestbedError(Exception):
    """An error with a message for the user."""


class UsageError(TestbedError, ValueError):
    """A command-line option or argument that cannot be used."""


class InputFileError(TestbedError, ValueError):
    """A command file, sweep specification or parameter file that cannot be used."""


class SystemFileError(TestbedError, ValueError):
    """A system description or package that cannot be used."""


class ExportError(TestbedError, ValueError):
    """A results folder or file that cannot be written."""


class MasterError(TestbedError, RuntimeError):
    """A co-simulation that cannot be set up or cannot go on."""


class RunStopped(MasterError):
    """A run that stopped before its stop time.

    ``time`` (s) is the last communication point recorded, ``component`` the FMU that
    stopped it (None for the master's own checks), ``reason`` the why in a few words;
    ``result`` holds every sample up to the stop unless they went to a sink. ``abandoned``
    is true when an FMI call was still in progress as the run ended.
    """

    abandoned = False

    def __init__(self, message, time=math.nan, component=None, reason="", result=None):
        super().__init__(message)
        self.time = time
        self.component = component
        self.reason = reason or message
        self.result = result


class DivergenceError(RunStopped):
    """The coupled system diverged (a non-finite value, or a guarded output beyond its limit)."""


class FmuRefused(RunStopped):
    """An FMU refused a call of the stepping loop (its reason is in the message)."""


class CallTimeout(RunStopped):
    """An FMI call that had not returned within the run's call time limit; the run ended without it."""


class Interrupted(KeyboardInterrupt):
    """A run stopped by Ctrl-C (SIGINT) or SIGTERM: after the macro step in progress, or at once
    (``detail`` says why) when a second signal comes or the step does not end.

    ``abandoned`` is true when an FMI call was still in progress as the run ended.
    """

    abandoned = False

    def __init__(self, signum, time=math.nan, result=None, detail=""):
        self.signal = signal.Signals(signum)
        self.time = time
        self.result = result
        self.detail = detail
        super().__init__(self.text())

    def text(self):
        return (self.signal.name + (f" at t = {self.time:g} s" if math.isfinite(self.time) else "")
                + (f"; {self.detail}" if self.detail else ""))
