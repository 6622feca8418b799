"""Benchmarks of the co-simulation (``testbed bench``)."""
