"""Parameter sweeps over a scenario: the machinery behind ``testbed sweep``.

- ``spec``: a spec file (TOML) or command-line options -> a checked plan and its runs;
- ``worker``: what runs on a worker: the package kept privately, one run, a batch of runs;
- ``run``: the sweep on the client: serial, or batched on Dask, with retries of lost tasks;
- ``journal``: each finished run appended as it arrives, read back by ``--resume``;
- ``files``: the table (CSV, Parquet), its JSON sidecar, each run's series.

``orchestrator/frontends/sweep.py`` is the command (options, progress, summary).
"""

from antenna_testbed.orchestrator.frontends.sweeps.cluster import LocalScheduler
from antenna_testbed.orchestrator.frontends.sweeps.run import Sweep, SweepInterrupted
from antenna_testbed.orchestrator.frontends.sweeps.spec import METRICS, build, load_spec, spec_from_args

__all__ = ["LocalScheduler", "METRICS", "Sweep", "SweepInterrupted", "build", "load_spec", "spec_from_args"]


def __getattr__(name):
    # Dask is imported only where it is used (a serial sweep, or the command's parser, does without)
    if name == "LocalScheduler":
        return LocalScheduler
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
