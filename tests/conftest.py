"""Test configuration: float64 everywhere (as the library requires), headless matplotlib,
the location of the shared real maps (tests that need them skip when it is absent), and one
persistent JAX compilation cache for the whole run.

The cache: most of the suite's time is XLA compiling the solver's loop for a method, a
formulation and a map shape, and the two pytest-xdist workers and the notebooks' kernels
compile many of the same programs. With ``JAX_COMPILATION_CACHE_DIR`` in the environment
(set here unless it is set already; the kernels inherit it), each program is compiled once
per run and read back by the others; a later run on the same machine starts warm. The key
is the program itself, so a changed solver compiles afresh."""

import os
import pathlib
import sys
import tempfile

os.environ.setdefault("JAX_COMPILATION_CACHE_DIR",
                      str(pathlib.Path(tempfile.gettempdir()) / f"hpf-jax-test-cache-{os.getuid()}"))
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.2")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_compilation_cache_dir", os.environ["JAX_COMPILATION_CACHE_DIR"])
jax.config.update("jax_persistent_cache_min_compile_time_secs",
                  float(os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"]))
os.environ.setdefault("MPLBACKEND", "Agg")

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))

import pytest  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"


@pytest.fixture
def shared_maps():
    path = SHARED / "maps"
    if not path.is_dir():
        pytest.skip(f"the shared real maps are not present at {path} (a user's fresh clone has none)")
    return path
