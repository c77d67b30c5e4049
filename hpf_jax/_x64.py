"""float64 guard for the public entry points.

The paper's tolerance (1e-16) is below float32's resolution (1.2e-7), so computing silently
in float32 would return a field that is wrong without saying so. hpf_jax never flips JAX's
global x64 switch behind the caller's back: it checks and tells the user how to turn it on.
"""

import jax

X64_HELP = (
    "hpf_jax computes in float64, but JAX's 64-bit mode is off, so every array would "
    "silently become float32. Enable it before creating any array:\n"
    "    import jax; jax.config.update('jax_enable_x64', True)\n"
    "or set the environment variable JAX_ENABLE_X64=1 before starting Python."
)


def require_x64() -> None:
    """Raise a RuntimeError that says how to enable float64 when JAX's x64 mode is off."""
    if not jax.config.jax_enable_x64:
        raise RuntimeError(X64_HELP)
