"""Physics and algorithms of the array-antenna test-bed servo (IPN PR 42-157), without FMI.

    parameters -- the one parameter table (paper, chosen and calibrated values) and the Table 3 targets
    units      -- DEG, to_deg(), to_rad(): the only unit conversions
    plant      -- amplifiers, motors, gears with backlash, antenna, encoder; exact 5 ms steps
    rate_loop  -- the digital proportional rate controller
    position   -- command preprocessor (Eq. 4) and PI position controller with feedforward and limiters
    backlash   -- countertorque between the drives (Eqs. 5-10)
    loop       -- the four cores stepped together in plain Python (reference and baseline)
    linear     -- the linearized sampled loop (analysis only; not packed into the FMUs)
    slaves     -- the thin pythonfmu wrappers, one FMU each
    build      -- builds the FMUs

Standard library only, except ``linear`` (NumPy, SciPy) and ``build`` (pythonfmu).
"""

__version__ = "0.1.0"
