"""The loop's wiring, declared once: who feeds whom, and in what causal order.

Every consumer reads it from here: the system package writer
(``orchestrator.engine.system``: the SSP's connections), the plain-Python loop
(``components.cores.loop.ClosedLoop``), the linearized model (``components.design.linear``:
which plant output closes which loop, and how many samples of delay a Jacobi
master adds to it), the benchmarks' per-component profile, and the tests.

A ``Link`` runs from a component's output to another's input, named as the FMUs
name their ports. Each core declares its ports (``INPUTS``, ``OUTPUTS``) in the
order its ``signals`` and ``step`` take and return them, and whether an output
depends on an input of the same sample (``FEEDTHROUGH``: the controllers; not the
plant, whose outputs describe its state). ``Wiring.order`` is the causal order a
dependency-ordered master evaluates them in: the plant first, then each
controller after every component that feeds it.

An input that no link feeds is driven from outside: the system input (the
position command), or held at 0 (``Plant.disturbance_torque`` in this loop).
"""

from collections import namedtuple
from dataclasses import dataclass, replace

from .backlash import Backlash
from .lqg import LQGRateLoop
from .plant import Plant
from .position import PositionController
from .rate_loop import RateLoop
from .wind import Wind

Link = namedtuple("Link", "source output target input")
"""One connection: ``source``'s ``output`` feeds ``target``'s ``input``."""

CORES = {"Plant": Plant, "RateLoop": RateLoop, "PositionController": PositionController, "Backlash": Backlash,
         "LQGRateLoop": LQGRateLoop, "Wind": Wind}
"""Component name -> its plain-Python core (the FMU of the same name wraps it). LQGRateLoop and Wind
(issue 12, docs/LQG.md) are not in the test bed's loop; the variants at the end of this module use them."""


class WiringError(ValueError):
    """A wiring that names a port that does not exist, feeds an input twice, or has no causal order."""


@dataclass(frozen=True)
class Wiring:
    """A closed loop: its components in causal order, its links and the input a command drives."""

    name: str
    order: tuple            # component names, in the order a dependency-ordered master evaluates them
    links: tuple            # Link, ...
    command: tuple          # (component, input) that the system input drives
    cores: dict = None      # component name -> core class (default CORES)

    def core(self, component):
        return (self.cores or CORES)[component]

    def source(self, component, port):
        """The Link that feeds ``component.port``, or None (driven from outside)."""
        for link in self.links:
            if link.target == component and link.input == port:
                return link
        return None

    def opened(self, link):
        """This wiring without ``link``: its input is then driven from outside (e.g. the rate
        loop alone, with the position controller's rate command cut)."""
        link = Link(*link)
        if link not in self.links:
            raise WiringError(f"{self.name}: no link {_text(link)} to open; links: "
                              + ", ".join(_text(k) for k in self.links))
        return replace(self, name=f"{self.name} without {_text(link)}",
                       links=tuple(k for k in self.links if k != link), command=(link.target, link.input))

    def path(self, start, end):
        """Components on the shortest chain of links from ``start`` to ``end`` (both included;
        ``start == end`` finds the loop through it)."""
        frontier, seen = [(start,)], set()
        while frontier:
            chain = frontier.pop(0)
            for link in self.links:
                if link.source == chain[-1] and link.target not in seen:
                    if link.target == end:
                        return chain + (end,)
                    seen.add(link.target)
                    frontier.append(chain + (link.target,))
        raise WiringError(f"{self.name}: no chain of links from {start} to {end}")

    def jacobi_delays(self, start, end):
        """Samples of delay a Jacobi master adds on the chain from ``start`` to ``end``: one per
        feedthrough component on it (each passes on what it computed from the held inputs)."""
        chain = self.path(start, end)
        inner = chain[1:-1] if start == end else chain[1:]
        return sum(1 for c in inner if self.core(c).FEEDTHROUGH)

    def check(self):
        """Raise WiringError unless every link joins existing ports, no input is fed twice,
        and ``order`` is causal. Returns self."""
        names = set(self.order)
        fed = set()
        for link in self.links:
            for comp in (link.source, link.target):
                if comp not in names:
                    raise WiringError(f"{self.name}: link {_text(link)} names {comp!r}, not a component of "
                                      f"the loop ({', '.join(self.order)})")
            if link.output not in self.core(link.source).OUTPUTS:
                raise WiringError(f"{self.name}: {link.source} has no output {link.output!r}; outputs: "
                                  + ", ".join(self.core(link.source).OUTPUTS))
            if link.input not in self.core(link.target).INPUTS:
                raise WiringError(f"{self.name}: {link.target} has no input {link.input!r}; inputs: "
                                  + ", ".join(self.core(link.target).INPUTS))
            if (link.target, link.input) in fed:
                raise WiringError(f"{self.name}: {link.target}.{link.input} is fed twice")
            fed.add((link.target, link.input))
        position = {c: i for i, c in enumerate(self.order)}
        for link in self.links:
            if self.core(link.target).FEEDTHROUGH and position[link.source] >= position[link.target] \
                    and self.core(link.source).FEEDTHROUGH:
                raise WiringError(f"{self.name}: {link.target} needs {link.source}'s {link.output} in the same "
                                  f"sample but comes first in the order {', '.join(self.order)}")
        if self.command[1] not in self.core(self.command[0]).INPUTS or self.source(*self.command):
            raise WiringError(f"{self.name}: the command drives {'.'.join(self.command)}, which is not a free input")
        return self


def _text(link):
    return f"{link.source}.{link.output} -> {link.target}.{link.input}"


TESTBED = Wiring(
    name="testbed",
    order=("Plant", "PositionController", "RateLoop", "Backlash"),
    links=(
        Link("Plant", "encoder_position", "PositionController", "encoder_position"),
        Link("PositionController", "rate_command", "RateLoop", "rate_command"),
        Link("Plant", "motor_rate", "RateLoop", "rate_feedback"),
        Link("RateLoop", "torque_command", "Backlash", "torque_command"),
        Link("Backlash", "torque_command_1", "Plant", "torque_command_1"),
        Link("Backlash", "torque_command_2", "Plant", "torque_command_2"),
    ),
    command=("PositionController", "position_command"),
).check()
"""The test bed's loop (Fig. 3 of the paper): the position controller, the rate loop and the
backlash controller around the plant."""

RATE_OPEN = Link("PositionController", "rate_command", "RateLoop", "rate_command")
"""The link cut to measure the rate loop alone (Fig. 11): the rate command is then the input."""

RATE_LOOP = TESTBED.opened(RATE_OPEN).check()
"""The rate loop alone: ``RateLoop.rate_command`` driven from outside."""


# ------------------------------------------------------------------ issue 12: the LQG rate loop and the wind
def _variant(name, rate, wind):
    """The test bed's loop with the rate controller ``rate`` (RateLoop or LQGRateLoop, the same ports)
    and, with ``wind``, the Wind's gust torque on the antenna (Plant.disturbance_torque)."""
    links = tuple(Link(rate if k.source == "RateLoop" else k.source, k.output,
                       rate if k.target == "RateLoop" else k.target, k.input) for k in TESTBED.links)
    order = tuple(rate if c == "RateLoop" else c for c in TESTBED.order)
    if wind:
        links += (Link("Wind", "disturbance_torque", "Plant", "disturbance_torque"),)
        order = ("Wind",) + order
    return Wiring(name=name, order=order, links=links, command=TESTBED.command).check()


WIND = _variant("testbed-wind", "RateLoop", wind=True)
"""The paper's loop (proportional rate controller) in the Wind's gusts."""

LQG = _variant("testbed-lqg", "LQGRateLoop", wind=False)
"""The test bed with the LQG rate controller instead of the proportional one."""

LQG_WIND = _variant("testbed-lqg-wind", "LQGRateLoop", wind=True)
"""The LQG rate controller in the Wind's gusts: with WIND, the same gusts on both controllers."""

LQG_RATE_OPEN = Link("PositionController", "rate_command", "LQGRateLoop", "rate_command")
"""The link cut to measure the LQG rate loop alone."""

LQG_RATE_LOOP = LQG.opened(LQG_RATE_OPEN).check()
"""The LQG rate loop alone: ``LQGRateLoop.rate_command`` driven from outside."""
