"""vehrecon_jax: vehicle pose, type and shape from stereo images (Coenen & Rottensteiner).

The package is laid out by concept (see ``../shared/DESIGN.md``):

- :mod:`vehrecon_jax.geometry` -- cameras, the ground frame G, vehicle states and KITTI labels.
- :mod:`vehrecon_jax.data` -- KITTI file formats and dataset walking, atomic writes.
- :mod:`vehrecon_jax.config` -- frozen, validated configuration loaded from TOML.
"""

from vehrecon_jax.errors import InputError

__all__ = ["InputError"]
__version__ = "0.1.0"
