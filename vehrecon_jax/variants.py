"""The ablation variants and their energy terms: the one table every other module reads.

The paper's "Test setup" compares five energies; ``full_refine`` (beyond the paper) is Full's
energy with the sampler's gradient refinement. Config validation (:mod:`vehrecon_jax.config`),
the energy (:mod:`vehrecon_jax.energy.total`), the pipeline (which drops :data:`CNN_TERMS`
without a CNN), the benchmark and the experiments read these names from here. Pure Python, no
JAX: the command line imports it to validate a config before any heavy import.
"""

from __future__ import annotations

#: Every energy term, by the name used in configs, reports and ``EnergyConfig.terms``.
ENERGY_TERMS = ("3d", "keypoint", "wireframe", "position", "orientation", "shape", "shape_mean")

#: Terms that read the CNN's outputs; without a CNN they are switched off (an orientation prior on
#: a uniform viewpoint distribution would pull every car towards the arbitrary first bin).
CNN_TERMS = ("keypoint", "wireframe", "orientation")

#: Terms of each variant (paper, "Test setup"), in the paper's order.
VARIANT_TERMS = {
    "base": ("3d", "shape_mean"),
    "base_s": ("3d", "shape"),
    "base_s_p_o": ("3d", "shape", "position", "orientation"),
    "base_k_w": ("3d", "keypoint", "wireframe", "shape_mean"),
    "full": ("3d", "keypoint", "wireframe", "position", "orientation", "shape"),
    "full_refine": ("3d", "keypoint", "wireframe", "position", "orientation", "shape"),
}

#: The variant names, in the paper's order.
VARIANTS = tuple(VARIANT_TERMS)

#: Variants whose sampler adds gradient refinement of its final seeds (beyond the paper); the
#: rule is applied by :func:`vehrecon_jax.config.smc_for_variant`.
REFINING_VARIANTS = ("full_refine",)
