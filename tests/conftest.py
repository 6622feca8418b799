import pytest


@pytest.fixture(scope="session")
def fmus_dir(tmp_path_factory):
    """The six FMUs and the packages of ``testbed build`` (testbed.ssp, testbed-wind.ssp, testbed-lqg.ssp),
    built once per test session from this checkout."""
    from antenna_testbed.components.fmu.build import MODELS, build_fmus
    from antenna_testbed.orchestrator.engine.system import write_packages

    dest = tmp_path_factory.mktemp("fmus")
    build = build_fmus(dest, models=list(MODELS))
    write_packages(build.fmus, dest)
    return dest


@pytest.fixture(scope="session")
def ssp(fmus_dir):
    return fmus_dir / "testbed.ssp"


@pytest.fixture(scope="session")
def wind_ssp(fmus_dir):
    """The paper's loop in the Wind's gusts (components.cores.wiring.WIND)."""
    return fmus_dir / "testbed-wind.ssp"


@pytest.fixture(scope="session")
def lqg_ssp(fmus_dir):
    """The LQG rate controller in the Wind's gusts (components.cores.wiring.LQG_WIND)."""
    return fmus_dir / "testbed-lqg.ssp"
