"""The cores stepped together in plain Python, with no FMI boundary, as ``components.cores.wiring`` wires them.

This is the reference the FMU co-simulation must equal (the same sampled loop,
in the same order as the dependency-ordered master) and the in-process
baseline of the benchmarks. Signals at the edges are in degrees.

Each sample: every core's ``signals`` in the wiring's causal order, each reading
its inputs from the outputs computed before it (the plant's, which depend on its
state only, first), then every core's ``step`` with the same inputs. An input no
link feeds is the command (the wiring's ``command``) or 0.
"""

from .units import DEG
from .wiring import RATE_LOOP, TESTBED


class ClosedLoop:
    """The test bed's cores closed at 5 ms (``wiring``, default ``components.cores.wiring.TESTBED``).

    ``params`` maps component name to a dict of SI parameter values.
    ``rate_input=True`` opens the position loop (``wiring.RATE_LOOP``): the rate command
    is then the input (rate-loop tests, Fig. 11). ``cores`` maps a component name to a core
    made by the caller, used instead of one made from ``params`` (an LQGRateLoop with its
    design: the checkout's cores carry none).
    """

    def __init__(self, params=None, rate_input=False, wiring=None, cores=None):
        params, given = params or {}, dict(cores or {})
        wiring = wiring or (RATE_LOOP if rate_input else TESTBED)
        unknown = set(params) - set(wiring.order)
        if unknown:
            raise ValueError(f"unknown component(s) {', '.join(sorted(unknown))}; allowed: {', '.join(wiring.order)}")
        self.wiring = wiring
        self.rate_input = rate_input
        if set(given) - set(wiring.order):
            raise ValueError(f"cores given for {', '.join(sorted(set(given) - set(wiring.order)))}, which the loop "
                             f"does not hold; allowed: {', '.join(wiring.order)}")
        self.cores = {name: given[name] if name in given else wiring.core(name)(**params.get(name, {}))
                      for name in wiring.order}
        self.plant = self.cores.get("Plant")
        self.dt = self.plant.dt
        # one slot per signal: 0 the command, 1 a constant 0, then every output in order
        slots = {}
        for name in wiring.order:
            for port in wiring.core(name).OUTPUTS:
                slots[(name, port)] = len(slots) + 2
        self._report = self._reported(wiring, slots)
        self.stages = []            # (name, core, input sources, first output slot), in causal order
        for name in wiring.order:
            cls = wiring.core(name)
            feeds = []
            for port in cls.INPUTS:
                link = wiring.source(name, port)
                feeds.append(slots[(link.source, link.output)] if link else
                             (0 if (name, port) == tuple(wiring.command) else 1))
            self.stages.append((name, self.cores[name], tuple(feeds), slots[(name, cls.OUTPUTS[0])]))
        self.source = self._source(slots)
        namespace = {"DEG": DEG, "cores": self.cores}
        exec(compile(self.source, f"<ClosedLoop {wiring.name}>", "exec"), namespace)
        self.step = namespace["step"]

    @staticmethod
    def _reported(wiring, slots):
        """Plant outputs under their own names, then the other outputs that feed a link (by port name)."""
        keys = [key for key in slots if key[0] == "Plant"]
        keys += [(k.source, k.output) for k in wiring.links if k.source != "Plant"]
        return list(dict.fromkeys(keys))

    def _source(self, slots):
        """The text of ``step``, one line per call: written from the wiring once, so that a sample
        costs the calls and nothing else (a loop over the stages costs a third more)."""
        def ref(slot):
            return {0: "c", 1: "0.0"}.get(slot, f"s{slot}")

        def outputs(name, first):
            n = len(self.wiring.core(name).OUTPUTS)
            return ", ".join(f"s{first + i}" for i in range(n)) + ("," if n == 1 else "")

        lines = ["def step(command_deg):",
                 '    """One sample: command (deg, or deg/s with rate_input) in, plant outputs (SI) before the',
                 '    step out, with the controllers\' linked outputs of this sample."""',
                 "    c = float(command_deg) * DEG"]
        for name, core, feeds, first in self.stages:
            args = ", ".join(ref(f) for f in feeds) if core.FEEDTHROUGH else ""
            lines.append(f"    {outputs(name, first)} = cores[{name!r}].signals({args})")
        for name, core, feeds, first in self.stages:
            lines.append(f"    cores[{name!r}].step({', '.join(ref(f) for f in feeds)})")
        lines.append("    return {" + ", ".join(f"{port!r}: s{slots[(comp, port)]}" for comp, port in self._report) + "}")
        return "\n".join(lines) + "\n"

    def signal_names(self):
        """The names ``step`` returns: the plant's outputs, then the linked controller outputs."""
        return [port for _, port in self._report]

    def run(self, commands_deg):
        """Step through a sequence of commands; return the list of per-sample outputs."""
        step = self.step
        return [step(c) for c in commands_deg]
