"""The co-simulation of the test-bed FMUs and what users run it with, in three parts that
import one way, each part only those before it (and ``components``):

    engine     -- system packages, the fmpy masters, records and result files, command files
    studies    -- the paper's experiments and the studies made of them
    frontends  -- the ``testbed`` command, the Python API, plots, sweeps

docs/ARCHITECTURE.md draws the whole house.
"""
