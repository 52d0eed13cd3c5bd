"""The multi-branch CNN (paper, "Multi-branch CNN"): model, training data, training, weight import,
inference. See :mod:`vehrecon_jax.cnn.model` for the architecture and its reading of the papers.
"""
