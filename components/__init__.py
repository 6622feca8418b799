"""The components of the array-antenna test-bed servo (IPN PR 42-157), in three parts that
import one way, each part only those before it:

    cores   -- the run-time physics, standard library only: what the FMUs run
    design  -- design-time analysis (NumPy, SciPy): the linearized loop, the LQG design
    fmu     -- the FMU packaging: slave classes, the FMUs' binary, the build

docs/ARCHITECTURE.md draws the whole house.
"""

__version__ = "0.1.0"
