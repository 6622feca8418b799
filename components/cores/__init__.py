"""The run-time physics of the test bed: the cores the FMUs wrap, standard library only.

    parameters -- the one parameter table (paper, chosen and calibrated values) and the Table 3 targets
    units      -- DEG, to_deg(), to_rad(): the only unit conversions
    clock      -- the 5 ms sample clock
    plant      -- amplifiers, motors, gears with backlash, antenna, encoder; exact 5 ms steps
    rate_loop  -- the digital proportional rate controller
    position   -- command preprocessor (Eq. 4) and PI position controller with feedforward and limiters
    backlash   -- countertorque between the drives (Eqs. 5-10)
    wind       -- the Davenport-spectrum gust torque
    lqg        -- the LQG rate controller (its design comes from components.design.lqg_design)
    wiring     -- who feeds whom, declared once
    loop       -- the cores stepped together in plain Python (reference and baseline)

Each FMU carries a copy of the modules its model runs (components.fmu.build); they import
each other relatively and nothing outside this package.
"""
