"""The examples in the docstrings run as written (under float64, as conftest.py sets)."""

import doctest
import importlib

import pytest

MODULES = ["hpf_jax._solve", "hpf_jax.solvers.settings", "hpf_jax.voxels"]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    module = importlib.import_module(name)
    failures, tried = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert failures == 0 and tried > 0
