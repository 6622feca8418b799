"""What users call: the ``testbed`` command (``cli``), the Python API (``api``), plots,
sweeps on Dask (``sweep``, ``sweeps``) and the FMI cross-check export (``crosscheck``).
"""
