"""Design-time analysis of the loop (NumPy, SciPy), never packed into an FMU: the linearized
sampled loop (``linear``) and the design of the LQG rate controller (``lqg_design``), whose
matrices a build writes into the LQGRateLoop FMU.
"""
