"""Co-simulation master and command line for the test-bed FMUs.

    system    -- the system description (SSP 1.0 package): components, connections, parameters
    master    -- load FMUs with fmpy, order by declared dependencies, step at 5 ms
    scenarios -- the paper's experiments as input signals
    analysis  -- bandwidth, settling time, steady-state error: arrays in, numbers out
    export    -- CSV with units sidecar, PNG plots
    cli       -- the ``testbed`` command
"""
