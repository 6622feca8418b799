"""What a build computed for this copy of the package: the LQG rate controller's design.

``components.fmu.build`` writes this module anew into each LQGRateLoop FMU it builds, with
the matrices ``components.design.lqg_design.design()`` computes (NumPy, SciPy) from the
parameter table, as plain lists: the FMU runs on the standard library alone. In the
checkout it is empty, and ``components.cores.lqg.default_design()`` computes the design.
"""

DESIGN = None
"""The design (a dict of plain lists, see components.design.lqg_design.design); None in the checkout."""
