"""Subcategory-aware Active Shape Model: topology, templates, CAD import, learning, visibility.

``load_shape_model(path=None, n_components=3)`` is the entry point for the stages that use the
model (path None: the template-learned default shipped in ``vehrecon_jax/assets``).
"""

from vehrecon_jax.shape.asset import load_shape_model, load_shape_model_from_config

__all__ = ["load_shape_model", "load_shape_model_from_config"]
