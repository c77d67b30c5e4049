"""Benchmarks of hpf_jax, run as ``python -m benchmarks.<name>`` (see benchmarks/README.md).

Not part of the installed package: they live beside the tests and write their figures to
``benchmarks/results/<name>/`` (git-ignored).
"""
