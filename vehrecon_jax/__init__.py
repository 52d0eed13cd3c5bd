"""vehrecon_jax: vehicle pose, type and shape from stereo images (Coenen & Rottensteiner).

The package is laid out by concept (see the README's layout table and ``docs/conventions.md``):
geometry, data, shape, stereo, detect, cnn, energy, inference, render/synth, eval, and
:mod:`vehrecon_jax.pipeline`, which chains them.

``vehrecon_jax.reconstruct(left, right, calib, config)`` reconstructs one stereo frame (see
:func:`vehrecon_jax.pipeline.reconstruct`); it is imported lazily so that ``import vehrecon_jax``
stays cheap.
"""

from vehrecon_jax.errors import InputError

__all__ = ["InputError", "reconstruct"]
__version__ = "0.1.0"


def __getattr__(name: str):
    if name == "reconstruct":
        from vehrecon_jax.pipeline import reconstruct

        return reconstruct
    raise AttributeError(f"module 'vehrecon_jax' has no attribute {name!r}")
