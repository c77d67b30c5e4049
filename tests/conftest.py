"""Test configuration: float64 everywhere (as the library requires), headless matplotlib,
one on-disk cache of compiled programs for the whole run, and the location of the shared real
maps (tests that need them skip when it is absent)."""

import os
import pathlib
import shutil
import sys
import tempfile

import jax

jax.config.update("jax_enable_x64", True)
os.environ.setdefault("MPLBACKEND", "Agg")

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))

import numpy as np  # noqa: E402
import pytest  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"


#: The run's cache of compiled programs, shared by the pytest-xdist workers and by every
#: process a test starts (the notebooks' kernels, the command line, the sharding check): most
#: of the suite's time is XLA compiling the same solver loops in several processes, and a
#: program compiled once is then read back (a first extended 4-BLSOR solve of a small map:
#: 7.8 s compiled, 2.1 s read back). JAX keys an entry by the program, its options and the
#: devices, so the results are those of a fresh compile. The run makes the folder and removes
#: it; a folder of the user's own (``JAX_COMPILATION_CACHE_DIR`` set before the run) is used
#: and kept.
CACHE_VARIABLE = "JAX_COMPILATION_CACHE_DIR"


def pytest_configure(config):
    if hasattr(config, "workerinput"):  # an xdist worker: it inherited the controller's folder
        return
    if not os.environ.get(CACHE_VARIABLE):
        os.environ[CACHE_VARIABLE] = tempfile.mkdtemp(prefix="hpf_jax-tests-xla-")
        config._hpf_jax_cache = os.environ[CACHE_VARIABLE]
    # programs that compile fast are cached too: the suite compiles thousands of them
    os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.2")
    # this process (the only one without xdist) imported jax before the variables were set
    jax.config.update("jax_compilation_cache_dir", os.environ[CACHE_VARIABLE])
    jax.config.update("jax_persistent_cache_min_compile_time_secs",
                      float(os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"]))


def pytest_unconfigure(config):
    path = getattr(config, "_hpf_jax_cache", None)
    if path:
        shutil.rmtree(path, ignore_errors=True)


@pytest.fixture
def shared_maps():
    path = SHARED / "maps"
    if not path.is_dir():
        pytest.skip(f"the shared real maps are not present at {path} (a user's fresh clone has none)")
    return path


@pytest.fixture
def record_loops(monkeypatch):
    """``record_loops(module, name)``: wraps the solver's cache of compiled pieces
    ``module.name`` (a function of the configuration returning a dict of pieces) so that each
    call of its loop pieces ``run`` and ``cells`` appends (piece, sweeps done, handed over)
    of the map (the batch's first) to the list it returns (``core.loop``'s ``hold``)."""

    def record(module, name):
        real, calls = getattr(module, name), []

        def compiled(*config):
            fns = real(*config)

            def recorded(piece):
                def call(*args):
                    out = fns[piece](*args)
                    calls.append((piece, int(np.asarray(out.k)[0]), bool(np.asarray(out.handover)[0])))
                    return out
                return call

            return dict(fns, run=recorded("run"), cells=recorded("cells"))

        monkeypatch.setattr(module, name, compiled)
        return calls

    return record
