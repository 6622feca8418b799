"""The plan of one communication point: in what order the master reads and writes the FMUs.

Pure data, no FMI: the connections in causal order (``causal_order``), and the schedule of
reads and writes that the two masters make of them (``schedule``). ``calls.bind`` turns a
schedule into the FMI calls of the stepping loop.
"""

from ..errors import MasterError


def causal_order(connections, deps):
    """Connections sorted so that each is read after every input its source output depends on.

    ``connections`` are tuples starting (start, start connector, end, end connector, ...);
    ``deps[component][output]`` lists the inputs that output depends on (ModelStructure).
    Inputs that no connection feeds (driven from outside) count as set. Raises MasterError
    naming the connections of an algebraic loop.
    """
    incoming = {(c[2], c[3]) for c in connections}
    pending = list(connections)
    done = set()
    order = []
    while pending:
        ready = [c for c in pending
                 if all((c[0], d) in done or (c[0], d) not in incoming for d in deps[c[0]].get(c[1], []))]
        if not ready:
            loop = ", ".join(f"{c[0]}.{c[1]} -> {c[2]}.{c[3]}" for c in pending)
            raise MasterError(f"algebraic loop: these connections depend on each other through "
                              f"direct feedthrough: {loop}")
        for c in ready:
            pending.remove(c)
            order.append(c)
            done.add((c[2], c[3]))
    return order


def schedule(names, order, reads, column, drives, deps, inputs_vr, algorithm, conversions=None):
    """The reads and writes of one communication point, in order.

    ``names``: the units in the package's order; ``order``: the connections in causal order,
    (a, ac, b, bc, source vr, destination vr); ``reads[unit]``: (output vrs, offset in the
    row); ``column[(unit, vr)]``: an output's index in the row; ``drives``: (unit, vr, _) of
    the inputs driven from outside; ``deps[unit][output]``: the inputs it depends on;
    ``inputs_vr[unit][input]``: their value references. Returns entries ``("read", unit,
    vrs, offset)`` and ``("write", unit, [(vr, ("row", i) or ("drive", j))])``; the write of a
    connection that converts its value (``conversions[(a, ac, b, bc)]``, SSP units:
    ``system.Conversion``) takes it as ``("row", i, factor, offset)``: the row's value times
    factor plus offset.
    """
    conversions = conversions or {}
    if algorithm == "jacobi":
        return _jacobi(names, order, reads, column, drives, conversions)
    return _gauss_seidel(names, order, reads, column, drives, deps, inputs_vr, conversions)


def _from_row(conv, i):
    """The source of a connection's write from row index ``i``: ("row", i), or ("row", i, factor,
    offset) when the connection converts the value (``conv``, a ``system.Conversion``)."""
    return ("row", i) if conv is None else ("row", i, conv.factor, conv.offset)


class _Writes:
    """Writes collected per unit and flushed into the schedule as one entry."""

    def __init__(self, names, out):
        self.pending = {name: [] for name in names}
        self.out = out

    def add(self, unit, vr, source):
        self.pending[unit].append((vr, source))

    def flush(self, unit):
        if self.pending[unit]:
            self.out.append(("write", unit, self.pending[unit]))
            self.pending[unit] = []


def _jacobi(names, order, reads, column, drives, conversions):
    """Every output read with the inputs of the previous point, then every input written."""
    out = []
    writes = _Writes(names, out)
    for u in names:
        vrs, offset = reads[u]
        if vrs:
            out.append(("read", u, vrs, offset))
    for a, ac, b, bc, svr, dvr in order:
        writes.add(b, dvr, _from_row(conversions.get((a, ac, b, bc)), column[(a, svr)]))
    for j, (comp, vr, _) in enumerate(drives):
        writes.add(comp, vr, ("drive", j))
    for u in names:
        writes.flush(u)
    return out


def _gauss_seidel(names, order, reads, column, drives, deps, inputs_vr, conversions):
    """Each unit read once every input its outputs depend on is written in this point; an output
    needed before that is read alone (a partial read)."""
    out = []
    writes = _Writes(names, out)
    incoming = {(b, dvr) for a, ac, b, bc, svr, dvr in order} | {(comp, vr) for comp, vr, _ in drives}
    written = set()                       # (unit, vr) set in this sample so far
    for j, (comp, vr, _) in enumerate(drives):
        writes.add(comp, vr, ("drive", j))
        written.add((comp, vr))
    done, partial = set(), set()

    def ready(u):
        """Every input that an output of u depends on is set (or fed by nothing)."""
        for inputs in deps[u].values():
            for d in inputs:
                vr = inputs_vr[u].get(d)
                if vr is not None and (u, vr) in incoming and (u, vr) not in written:
                    return False
        return True

    for a, ac, b, bc, svr, dvr in order:
        if a not in done:
            if ready(a):
                writes.flush(a)
                vrs, offset = reads[a]
                out.append(("read", a, vrs, offset))
                done.add(a)
            elif (a, svr) not in partial:
                writes.flush(a)
                out.append(("read", a, [svr], column[(a, svr)]))
                partial.add((a, svr))
        writes.add(b, dvr, _from_row(conversions.get((a, ac, b, bc)), column[(a, svr)]))
        written.add((b, dvr))
    for u in names:
        if u not in done and reads[u][0]:
            writes.flush(u)
            vrs, offset = reads[u]
            out.append(("read", u, vrs, offset))
    for u in names:
        writes.flush(u)
    return out
