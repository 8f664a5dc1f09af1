import pytest


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory):
    """Every pmexo FMU, built once per test session into a temporary folder."""
    from pmexo_fmu.build import build_fmus

    out = tmp_path_factory.mktemp("fmus")
    build_fmus(out)
    return out
