import signal

import pytest

# The stop signals at their defaults, whatever this suite was started with (a job started with &
# in a shell without job control ignores SIGINT, nohup ignores SIGHUP): pmexo keeps a signal it
# was started with ignored, and the tests that stop a run with one need it delivered.
for _sig, _default in ((signal.SIGINT, signal.default_int_handler), (signal.SIGTERM, signal.SIG_DFL),
                       (signal.SIGHUP, signal.SIG_DFL), (signal.SIGUSR1, signal.SIG_DFL)):
    if signal.getsignal(_sig) is signal.SIG_IGN:
        signal.signal(_sig, _default)


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory):
    """Every pmexo FMU, built once per test session into a temporary folder."""
    from pmexo_fmu.build.fmu_set import build_fmus

    out = tmp_path_factory.mktemp("fmus")
    build_fmus(out)
    return out


@pytest.fixture(scope="session")
def probe_fmu(tmp_path_factory):
    """A small generic pythonfmu FMU (no declared dependencies, non-Real ports, faults on request)."""
    import os

    from pythonfmu.builder import FmuBuilder

    out = tmp_path_factory.mktemp("probe")
    src = os.path.join(os.path.dirname(__file__), "fmu_sources", "pmexo_test_probe.py")
    return str(FmuBuilder.build_FMU(src, dest=out))


@pytest.fixture(scope="session")
def integrator_fmu(tmp_path_factory):
    """A second generic pythonfmu FMU with a state (dx/dt = u), from no package of this project."""
    import os

    from pythonfmu.builder import FmuBuilder

    out = tmp_path_factory.mktemp("integrator")
    src = os.path.join(os.path.dirname(__file__), "fmu_sources", "pmexo_test_integrator.py")
    return str(FmuBuilder.build_FMU(src, dest=out))


@pytest.fixture(scope="session")
def c_binary(fmu_dir):
    """Skip a test of the C controller FMU when the build had no C compiler (its FMU then
    carries its sources alone, and the build warned)."""
    import sys
    import zipfile

    with zipfile.ZipFile(fmu_dir / "SlidingModeControllerC.fmu") as z:
        if not sys.platform.startswith("linux") or "binaries/linux64/SlidingModeControllerC.so" not in z.namelist():
            pytest.skip("the C controller FMU has no linux64 binary here (no C compiler at build time)")
