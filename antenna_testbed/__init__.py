"""antenna-testbed-fmi: the JPL array-antenna test-bed servo as FMI 2.0 co-simulation FMUs.

The installed package holds the repository's folders under one name of its own:

- ``antenna_testbed.components``: the physics and the FMUs (``components/``);
- ``antenna_testbed.orchestrator``: the masters, the experiments, the ``testbed`` command
  (``orchestrator/``);
- ``antenna_testbed.benchmarks``: the benchmarks (``benchmarks/``);
- ``antenna_testbed.api``: the Python API for scripted runs (``orchestrator/frontends/api.py``).

    from antenna_testbed import api
    run = api.run("small-step", {"Plant.encoder_resolution": 0.0})
"""

import os

_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if os.path.isfile(os.path.join(_ROOT, "pyproject.toml")) and os.path.isfile(os.path.join(_ROOT, "components", "cores", "wiring.py")):
    # a checkout (not an installed copy): its folders are this package's subpackages
    __path__.append(_ROOT)

from .components import __version__  # noqa: E402

__all__ = ["__version__", "api"]


def __getattr__(name):
    if name == "api":                     # numpy, pandas and fmpy only when the API is used
        from .orchestrator.frontends import api

        return api
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
