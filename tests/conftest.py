"""Test configuration: float64 everywhere (as the library requires), headless matplotlib,
and the location of the shared real maps (tests that need them skip when it is absent)."""

import os
import pathlib
import sys

import jax

jax.config.update("jax_enable_x64", True)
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
