"""The project's own maps, installed as the package ``hpf_jax.maps``.

This folder stays at the top of the repository and ships inside the installed package as
``hpf_jax.maps`` (``package-dir`` in ``pyproject.toml``); ``hpf_jax.io.project_map`` finds
the files with :mod:`importlib.resources`. Nothing here is imported by the library:
``generate.py`` is a script that redraws the maps (``python maps/generate.py``).
"""
