import pytest


@pytest.fixture(scope="session")
def fmus_dir(tmp_path_factory):
    """The four FMUs and testbed.ssp, built once per test session from this checkout."""
    from components.build import build_fmus
    from orchestrator.system import default_system, write_ssp

    dest = tmp_path_factory.mktemp("fmus")
    fmus = build_fmus(dest)
    write_ssp(default_system(), fmus, dest / "testbed.ssp")
    return dest


@pytest.fixture(scope="session")
def ssp(fmus_dir):
    return fmus_dir / "testbed.ssp"
