"""Configuration: frozen dataclasses, one section per stage, loaded from TOML and validated.

A config file holds any subset of the sections below; missing keys take the defaults (the
paper's parameters, but for the two measured choices the comments of ``[stereo]
sigma_disparity_px`` and ``[energy] variant`` explain). Unknown keys and wrongly typed values raise
:class:`~vehrecon_jax.errors.InputError` naming the file and the dotted key, e.g.
``full.toml: [smc].n_particles: expected int, got str 'many'``.

Configs are hashable, so they can be static arguments of jitted functions. Stages are written
against their own section (e.g. a matcher takes a ``StereoConfig``) and import this module for its
type and defaults; only the pipeline, the command line and the benchmark read a whole
:class:`Config`. The variants and their terms are not defined here but in
:mod:`vehrecon_jax.variants`.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
import types
import typing
from pathlib import Path
from typing import Any

from vehrecon_jax.errors import InputError
from vehrecon_jax.variants import ENERGY_TERMS, REFINING_VARIANTS, VARIANTS

#: The CNN weights shipped in the package (``[cnn] weights = "shipped"``), trained on scene
#: crops of the learning part of the CAD split and of template vehicles
#: (``data_cards/cnn_narrow_scene_templates.md``).
SHIPPED_CNN = Path(__file__).resolve().parent / "assets" / "cnn_narrow_scene_templates"


def _positive(name: str, value) -> None:
    if not value > 0:
        raise ValueError(f"{name} must be positive, got {value!r}")


def _choice(name: str, value, choices) -> None:
    if value not in choices:
        raise ValueError(f"{name} must be one of {', '.join(choices)}; got {value!r}")


@dataclasses.dataclass(frozen=True)
class StereoConfig:
    """Dense matching (paper: ELAS; here SGBM by default, docs/conventions.md), triangulation.

    The SGBM defaults (pre-filter cap 15, uniqueness 15, speckle window 200) were chosen on KITTI
    2015 frame 000046 (docs/benchmarks.md, "Stereo", where the untuned OpenCV-style settings are
    reported beside them); P1/P2 are ``factor * channels * block_size**2`` as in OpenCV's sample.
    """

    matcher: str = "sgbm"  # "sgbm" | "elas"
    mode: str = "sgbm_3way"  # OpenCV StereoSGBM mode: "sgbm" | "sgbm_3way" | "hh" | "hh4"
    min_disparity: int = 0  # smallest disparity searched [px]
    num_disparities: int = 128  # disparity range searched [px], a multiple of 16
    block_size: int = 5  # matching window side [px], odd
    p1_factor: int = 8  # SGBM P1 = factor * channels * block_size^2 (small jumps)
    p2_factor: int = 32  # SGBM P2 = factor * channels * block_size^2 (large jumps)
    pre_filter_cap: int = 15  # clip of the x-derivative prefilter (OpenCV)
    uniqueness_ratio: int = 15  # best cost must beat the second by this [%]
    speckle_window_size: int = 200  # largest speckle removed [px area]
    speckle_range: int = 2  # disparity variation within a speckle [px]
    left_right_max_diff: float = 1.0  # left-right consistency tolerance in pixels (< 0: off)
    # sigma_disp of the paper's error propagation. Paper: 1 px (its assumption for ELAS on KITTI);
    # default: SGBM's 0.39 px measured on the rendered learning scenes (docs/results.md, Part
    # 0d; experiments/disparity_noise.py measures it on a root with ground-truth disparity and
    # vehicle masks); experiments/configs/calibration/sigma_disparity_paper.toml sets the paper's.
    # Also the tolerance (with 0.25 m of depth) of the ground seen under detected vehicles
    sigma_disparity_px: float = 0.39
    max_depth_m: float = 80.0  # points farther away (disparity below fB/80 ~ 5 px) are dropped

    def __post_init__(self):
        _choice("matcher", self.matcher, ("sgbm", "elas"))
        _choice("mode", self.mode, ("sgbm", "sgbm_3way", "hh", "hh4"))
        _positive("num_disparities", self.num_disparities)
        if self.num_disparities % 16:
            raise ValueError("num_disparities must be a multiple of 16")
        if self.block_size < 1 or self.block_size % 2 == 0:
            raise ValueError(f"block_size must be odd and positive, got {self.block_size}")
        if not 0 < self.p1_factor < self.p2_factor:
            raise ValueError("need 0 < p1_factor < p2_factor (SGBM smoothness penalties)")
        _positive("sigma_disparity_px", self.sigma_disparity_px)
        _positive("max_depth_m", self.max_depth_m)


@dataclasses.dataclass(frozen=True)
class SceneConfig:
    """Ground plane and free-space grid (paper, "Scene layout")."""

    ransac_iterations: int = 500  # ground-plane RANSAC hypotheses
    ransac_inlier_m: float = 0.10  # inlier distance to the plane [m]
    ransac_max_depth_m: float = 30.0  # only nearer points vote (their heights are accurate)
    ransac_min_inlier_fraction: float = 0.10  # of the candidates (points below the camera)
    prior_camera_height_m: float = 1.65  # expected camera height above the road [m] (KITTI)
    camera_height_tolerance_m: float = 0.6  # accepted planes: |d - prior| <= this
    max_plane_tilt_deg: float = 15.0  # accepted planes: angle(n, -y_C) <= this
    ground_sigma_factor: float = 2.0  # ground point: |height| <= max(inlier, k * sigma_height)
    object_max_height_m: float = 3.0  # object points higher than this (canopies) are not counted
    cell_size_m: float = 0.25  # l_Phi
    grid_range_m: float = 60.0  # along x_G, from the camera foot
    grid_lateral_m: float = 30.0  # along y_G, to each side
    max_vehicle_points: int = 2000  # points per vehicle kept for E_3D (subsampled)
    vehicle_cluster_cell_m: float = 0.3  # bird's-eye connectivity used to drop leaking points
    # Beyond the paper: the position prior's grid leaves out the ground seen under the detected
    # vehicles (it is free space only to the matcher); false: the layout's grid as it is.
    clear_under_vehicles: bool = True
    seed: int = 0  # RANSAC sampling

    def __post_init__(self):
        _positive("ransac_iterations", self.ransac_iterations)
        _positive("ransac_inlier_m", self.ransac_inlier_m)
        _positive("cell_size_m", self.cell_size_m)
        _positive("grid_range_m", self.grid_range_m)
        _positive("grid_lateral_m", self.grid_lateral_m)
        _positive("max_vehicle_points", self.max_vehicle_points)
        _positive("vehicle_cluster_cell_m", self.vehicle_cluster_cell_m)


@dataclasses.dataclass(frozen=True)
class ShapeConfig:
    """Active Shape Model (paper, "Subcategory-aware shape prior"; n_s = 3)."""

    asm_path: str = ""  # empty: the template-learned default shipped with the package
    n_components: int = 3  # n_s, ASM components fitted per vehicle (paper: 3)

    def __post_init__(self):
        _positive("n_components", self.n_components)


#: The relative weights of the energy terms, the fields ``--energy-weights`` may set.
WEIGHT_FIELDS = ("w_3d", "w_keypoint", "w_wireframe", "w_position", "w_orientation", "w_shape")


@dataclasses.dataclass(frozen=True)
class EnergyConfig:
    """Which terms are on and their relative weights (paper default: all 1).

    ``variant`` selects the terms of the paper's ablation (energy/total.py); a non-empty
    ``terms`` list overrides it with any subset of ENERGY_TERMS.
    """

    # the paper's ablation: base | base_s | base_s_p_o | base_k_w | full | full_refine. Default:
    # the paper's Full energy with gradient refinement of the sampler's seeds (beyond the paper;
    # "full" is the paper's sampler alone), the variant that meets the heading bounds
    variant: str = "full_refine"
    terms: tuple[str, ...] = ()  # explicit term list overriding the variant (empty: the variant's)
    w_3d: float = 1.0  # weight of E_3D, point-to-surface Huber (paper: 1)
    w_keypoint: float = 1.0  # weight of E_K, keypoint heatmaps (paper: 1)
    w_wireframe: float = 1.0  # weight of E_W, wireframe heatmaps (paper: 1)
    w_position: float = 1.0  # weight of E_P, free-space position prior (paper: 1)
    w_orientation: float = 1.0  # weight of E_O, CNN viewpoint prior (paper: 1)
    w_shape: float = 1.0  # weight of E_S, subcategory shape prior (paper: 1)
    sigma_model_m: float = 0.10  # sigma_M, ASM generalisation error
    heatmap_size: int = 56  # resolution the energies sample heatmaps at
    # Beyond the paper (0 = the paper): zero pixels around each CNN heatmap, so that model
    # edges outside the detection box count against E_W (energy.heatmap.pad_heatmaps).
    heatmap_margin: int = 0

    def __post_init__(self):
        _choice("variant", self.variant, VARIANTS)
        object.__setattr__(self, "terms", tuple(self.terms))  # TOML gives a list; keep hashable
        for term in self.terms:
            _choice("terms[]", term, ENERGY_TERMS)
        if len(set(self.terms)) != len(self.terms):
            raise ValueError(f"terms must not repeat, got {list(self.terms)}")
        for name in WEIGHT_FIELDS:
            if not getattr(self, name) >= 0:
                raise ValueError(f"{name} must be non-negative, got {getattr(self, name)!r}")
        _positive("sigma_model_m", self.sigma_model_m)
        _positive("heatmap_size", self.heatmap_size)
        if not (isinstance(self.heatmap_margin, int) and self.heatmap_margin >= 0):
            raise ValueError(f"heatmap_margin must be an integer >= 0, got {self.heatmap_margin!r}")


@dataclasses.dataclass(frozen=True)
class SMCConfig:
    """Sequential Monte Carlo (paper, "Inference"; n_p = 200, n_it = 10, n_b = 10)."""

    n_particles: int = 200  # n_p, particles per population (paper: 200)
    n_iterations: int = 10  # n_it, populations after the first (paper: 10)
    n_seeds: int = 10  # n_b, seeds kept per population (paper: 10)
    heading_interval_deg: float = 180.0  # w_0 heading half-width [deg] (paper: 180)
    position_interval_m: float = 1.5  # w_0 position half-width, both axes [m] (paper: 1.5)
    shape_interval: float = 3.0  # w_0 half-width of each shape coefficient [sigmas] (paper: 3)
    shrink: float = 0.85  # half-widths shrink by this per population (paper: 0.85)
    # Each seed is the first of its own offspring (and s_0^1 the first initial particle), so
    # the population's best energy never increases; False: all offspring are fresh draws.
    keep_seeds: bool = True
    # 0: the paper's n_b lowest particles as seeds. > 0 (beyond the paper): seeds at least this
    # far apart (Chebyshev, in units of the current half-widths), keeping distinct modes alive.
    seed_separation: float = 0.0
    # True (beyond the paper): half the seeds from each heading hemisphere around the best
    # particle, so the front/back-turned hypothesis stays alive to the last population and
    # the energy, not the first populations' luck, picks between them. Needs an even n_seeds.
    front_back_seeds: bool = False
    # Beyond the paper: compare each result with itself turned by 180 degrees and keep the
    # lower energy (the turned state is checked, not sampled); false: the sampler's result.
    front_back_check: bool = True
    # Gradient refinement of the final seeds (beyond the paper) for any variant; full_refine (the
    # default variant) refines regardless of this switch (Config.sampler)
    refine: bool = False
    refine_method: str = "adam"  # "adam" | "lbfgs" (both from optax)
    refine_steps: int = 50  # optimiser steps of the refinement
    refine_learning_rate: float = 0.01  # step size of the refinement
    # Seeds refined: the k lowest-energy of the n_b (the others stay as sampled); 0: all n_b.
    # The refinement's cost is about linear in it (the package default refines all).
    refine_seeds: int = 0
    # Padding for vmap over vehicles: per-vehicle point counts are padded to the smallest
    # bucket that holds them; the vehicles run in calls of the largest vehicle bucket they fill,
    # a remainder padded to the smallest (5 vehicles: 4 + 1; inference/batching.py
    # vehicle_chunks), one compilation per bucket pair; beyond the largest, its next multiple.
    point_buckets: tuple[int, ...] = (256, 512, 1024, 2048, 4096)
    # vehicle counts compiled for (see point_buckets)
    vehicle_buckets: tuple[int, ...] = (1, 2, 4, 8, 16, 32)
    # Vehicles evaluated at once inside each compiled call (lax.map with this batch size over a
    # vmap): bounds memory, which grows with vehicles x particles x energy temporaries. 0: all
    # at once, and all vehicles in one call padded to the bucket of their count.
    vehicle_batch_size: int = 4

    def __post_init__(self):
        for name in ("n_particles", "n_iterations", "n_seeds", "refine_steps"):
            _positive(name, getattr(self, name))
        if self.seed_separation < 0:
            raise ValueError("seed_separation must be >= 0 (0: the paper's lowest-n_b seeds)")
        if self.vehicle_batch_size < 0:
            raise ValueError("vehicle_batch_size must be >= 0 (0: all vehicles at once)")
        if self.n_seeds > self.n_particles:
            raise ValueError("n_seeds must not exceed n_particles")
        if self.front_back_seeds and (self.n_seeds % 2 or self.seed_separation > 0):
            raise ValueError("front_back_seeds needs an even n_seeds and seed_separation = 0")
        if self.n_particles % self.n_seeds:
            raise ValueError("n_particles must be a multiple of n_seeds (equal offspring per seed)")
        if not 0 < self.shrink <= 1:
            raise ValueError("shrink must be in (0, 1]")
        _choice("refine_method", self.refine_method, ("adam", "lbfgs"))
        _positive("refine_learning_rate", self.refine_learning_rate)
        if not 0 <= self.refine_seeds <= self.n_seeds:
            raise ValueError(
                f"refine_seeds must be in [0, n_seeds = {self.n_seeds}] (0: all seeds), "
                f"got {self.refine_seeds}"
            )
        for name in ("point_buckets", "vehicle_buckets"):
            buckets = tuple(int(b) for b in getattr(self, name))  # TOML gives lists: hashable
            if not buckets or any(b <= 0 for b in buckets) or list(buckets) != sorted(buckets):
                raise ValueError(f"{name} must be non-empty, positive and increasing")
            object.__setattr__(self, name, buckets)


#: Beyond the paper: the paper's budget of energy evaluations (n_p (n_it + 1) = 2,200) spent on
#: twice the iterations with half the particles (2,100). The intervals shrink by 0.85 per
#: iteration either way, so the last population is drawn within +-0.06 m and +-7 deg of its
#: seeds instead of +-0.35 m and +-42 deg (paper); on the recovery scenes of
#: ``tests/inference/test_recovery.py`` Full then meets the sampler issue's criterion (10/10
#: within 0.25 m and 5 deg for each of three keys; the paper's schedule 4-8/10). The same
#: override as ``experiments/configs/schedules/long.toml``.
LONG_SCHEDULE = {"n_particles": 100, "n_iterations": 20}


@dataclasses.dataclass(frozen=True)
class CNNConfig:
    """Multi-branch CNN (paper, "Multi-branch CNN"; training: "Parameter setting and training").

    ``input_size`` is the crop size the network is trained for (paper: 224); the weights folder
    records it, and inference uses the recorded one. The narrow configuration is trained at a
    smaller size on CPU (see ``docs/benchmarks.md``).
    """

    # "shipped" (default): the weights shipped in the package (SHIPPED_CNN,
    # data_cards/cnn_narrow_scene_templates.md); a folder; "" or "none": no CNN (the CNN terms
    # fall back to uninformative observations)
    weights: str = "shipped"
    width: str = "narrow"  # "vgg19" | "narrow"
    input_size: int = 224  # crop side [px] (paper: 224; multiple of 16)
    viewpoint_levels: tuple[int, ...] = (8, 16, 32, 64)  # hierarchical bins, coarse to fine
    preprocessing: str = "centre"  # "centre" | "torchvision" | "caffe" (imported VGG19)
    freeze_input_branch: bool = False  # paper: frozen (ImageNet-initialised); here from scratch
    # Beyond the paper: train on RGB plus the crop's relative depth from the frame's disparity
    # (vehrecon_jax/cnn/depth_channel.py; scene crops rendered with --depth-channel). Inference
    # reads the channel count from the weights.
    depth_channel: bool = False
    # Beyond the paper: test-time augmentation (vehrecon_jax/cnn/test_time.py). The viewpoint and
    # type distributions are averaged over this many boxes around each detection (its own box
    # included; 1 = the own box only, the paper) ... (16 / 0.05 / mirrored: chosen on the stereo
    # detector's boxes of 200 learning frames, docs/results.md Part 0f)
    test_time_boxes: int = 16
    test_time_jitter: float = 0.05  # ... whose edges move by this fraction of the box size (s.d.)
    test_time_mirror: bool = True  # ... and over their mirror images (viewpoint read mirrored)
    # Training (paper: Adam beta1 0.9, beta2 0.999, lr 1e-4, batch 50, x0.1 after 5 epochs
    # without validation improvement, dropout 0.5 on the FC layers).
    learning_rate: float = 1e-4
    adam_b1: float = 0.9  # Adam beta1 (paper: 0.9)
    adam_b2: float = 0.999  # Adam beta2 (paper: 0.999)
    batch_size: int = 50  # crops per step (paper: 50)
    epochs: int = 30  # training epochs
    plateau_patience: int = 5  # epochs without validation gain before the step shrinks (paper: 5)
    plateau_factor: float = 0.1  # learning-rate factor at a plateau (paper: 0.1)
    dropout_rate: float = 0.5  # dropout on the FC layers (paper: 0.5)
    # Augmentation (paper): occluding clip of 0-20% of the box width, gamma in [0.1, 2.0].
    max_occlusion: float = 0.2
    gamma_min: float = 0.1  # smallest gamma of the augmentation (paper: 0.1)
    gamma_max: float = 2.0  # largest gamma of the augmentation (paper: 2.0)
    # Targets and loss (not in the paper; see vehrecon_jax/cnn/train.py).
    keypoint_sigma: float = 0.02  # Gaussian blob sigma, fraction of the crop size
    wireframe_sigma: float = 0.012  # wireframe line sigma, fraction of the crop size
    heatmap_pos_weight: float = 10.0  # BCE weight 1 + w * target against the sparse positives
    heatmap_loss_weight: float = 1.0  # weight of the heatmap losses beside viewpoint and type
    # Rendered training data (vehrecon_jax/cnn/training_data.py).
    n_train: int = 2000
    n_val: int = 300  # rendered validation crops
    train_template_seed: int = 0  # template vehicle set for training crops
    val_template_seed: int = 1  # a different (held-out) set for validation crops
    seed: int = 0  # PRNG seed of initialisation, batches and augmentation

    @property
    def enabled(self) -> bool:
        """Whether a CNN is configured (``weights`` neither empty nor "none")."""
        return self.weights.strip().lower() not in ("", "none")

    @property
    def weights_path(self) -> str:
        """The weights folder (``"shipped"`` resolved to :data:`SHIPPED_CNN`); "" without CNN."""
        if not self.enabled:
            return ""
        if self.weights.strip().lower() == "shipped":
            return str(SHIPPED_CNN)
        return self.weights

    def __post_init__(self):
        _choice("width", self.width, ("vgg19", "narrow"))
        _choice("preprocessing", self.preprocessing, ("centre", "torchvision", "caffe"))
        if self.input_size <= 0 or self.input_size % 16:
            raise ValueError(f"input_size must be a positive multiple of 16, got {self.input_size}")
        levels = tuple(int(n) for n in self.viewpoint_levels)
        if (
            not levels
            or levels[0] < 1
            or any(b % a for a, b in zip(levels[:-1], levels[1:], strict=True))
        ):
            raise ValueError(
                f"viewpoint_levels must be positive and each divide the next: {levels}"
            )
        object.__setattr__(self, "viewpoint_levels", levels)
        for name in (
            "learning_rate",
            "batch_size",
            "epochs",
            "plateau_patience",
            "n_train",
            "n_val",
            "keypoint_sigma",
            "wireframe_sigma",
        ):
            _positive(name, getattr(self, name))
        if not 0 < self.plateau_factor < 1:
            raise ValueError("plateau_factor must be in (0, 1)")
        if not 0 <= self.dropout_rate < 1:
            raise ValueError("dropout_rate must be in [0, 1)")
        if not 0 <= self.max_occlusion < 1:
            raise ValueError("max_occlusion must be in [0, 1)")
        if not 0 < self.gamma_min <= self.gamma_max:
            raise ValueError("need 0 < gamma_min <= gamma_max")
        if int(self.test_time_boxes) != self.test_time_boxes or self.test_time_boxes < 1:
            raise ValueError(f"test_time_boxes must be an integer >= 1, got {self.test_time_boxes}")
        if not math.isfinite(self.test_time_jitter) or self.test_time_jitter < 0:
            raise ValueError(
                f"test_time_jitter must be finite and >= 0, got {self.test_time_jitter}"
            )


@dataclasses.dataclass(frozen=True)
class DetectConfig:
    """Where detections come from, and the weight-free stereo detector's vehicle-size rules."""

    source: str = "stereo"  # "stereo" | "labels" | a path to a detections file
    label_types: tuple[str, ...] = ("Car", "Van")  # label rows that become detections
    label_box_margin_m: float = 0.25  # mask = box pixels whose point is within the 3D box + this
    min_object_height_m: float = 0.30  # detector: points this high above the road are objects
    max_object_height_m: float = 2.50  # ... and lower than this (roofs of vans; not canopies)
    max_depth_m: float = 40.0  # detector ignores points farther away
    bev_cell_m: float = 0.20  # bird's-eye occupancy cell for clustering
    min_cell_points: int = 3  # a cell is occupied with at least this many points
    min_cluster_points: int = 150  # fewer points: no vehicle
    min_length_m: float = 1.5  # longest footprint side (partly seen, truncated cars included)
    max_length_m: float = 7.0  # longest footprint side at most this [m]
    max_width_m: float = 3.0  # shorter footprint side
    min_top_m: float = 0.9  # the cluster's top (95th percentile height) must lie in [min, max]
    max_top_m: float = 2.2  # ... and at most this [m]
    split_length_m: float = 5.5  # longer clusters are cut at their deepest valley
    # cut where the point profile falls below this times the lower peak
    split_valley_ratio: float = 0.25
    # wider clusters (two cars side by side) are cut across, the same way; inf: never
    split_width_m: float = math.inf
    min_box_height_px: float = 15.0  # image boxes lower than this are dropped [px]
    min_box_width_m: float = 0.4  # box width at the cluster's depth (rejects poles, signs)
    max_box_height_m: float = 2.4  # box height at the cluster's depth (rejects poles, signs)
    # cells with at least min_cell_points object points higher than this [m] are structure
    # (walls, trunks, poles) and not clustered; inf keeps them (the rules before issue 17)
    structure_height_m: float = math.inf
    # ... when at least this fraction of the cell's object points lie that high
    structure_min_fraction: float = 0.0
    # the mask takes the cluster cells' object points up to its top (95th percentile) plus this
    # [m]; inf takes them at any height (a canopy above a car then stretches its box)
    mask_top_margin_m: float = math.inf
    # learned check of the stereo detector's clusters (beyond the paper; detect/verifier.py):
    # "" (off), "shipped" (vehrecon_jax/assets/detector_verifier.json) or a path
    verifier: str = ""
    # learned check of each stereo detection after the CNN stage, from its cluster's geometry and
    # the CNN's heatmap peaks (beyond the paper; cnn/appearance.py, pipeline/stages.py
    # verify_appearance): "" (off), "shipped" (vehrecon_jax/assets/detector_appearance_verifier
    # .json) or a path; needs the CNN ([cnn] weights)
    appearance_verifier: str = ""
    # learned correction of the stereo detector's image boxes (beyond the paper;
    # detect/box_correction.py): "" (off), "shipped" (vehrecon_jax/assets/detector_box_correction
    # .json) or a path
    box_correction: str = ""

    def __post_init__(self):
        if not self.source:
            raise ValueError("source must not be empty")
        object.__setattr__(self, "label_types", tuple(self.label_types))
        # NaN fails every comparison, so a rule set to it would silently drop every cluster
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if isinstance(value, float) and math.isnan(value):
                off = " (inf turns it off)" if field.default == math.inf else ""
                raise ValueError(f"{field.name} must be a number{off}, not NaN")
        if not 0 <= self.min_object_height_m < self.max_object_height_m:
            raise ValueError("need 0 <= min_object_height_m < max_object_height_m")
        if not 0 < self.min_length_m < self.max_length_m:
            raise ValueError("need 0 < min_length_m < max_length_m")
        _positive("bev_cell_m", self.bev_cell_m)
        _positive("max_depth_m", self.max_depth_m)
        _positive("split_width_m", self.split_width_m)
        if self.mask_top_margin_m < 0:
            raise ValueError("mask_top_margin_m must be >= 0 (inf: no cap)")
        if not 0.0 <= self.structure_min_fraction <= 1.0:
            raise ValueError("structure_min_fraction must lie in [0, 1]")
        for name in ("max_width_m", "split_length_m", "max_box_height_m", "max_top_m"):
            _positive(name, getattr(self, name))
        for name in ("label_box_margin_m", "min_top_m", "min_box_height_px", "min_box_width_m"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)!r}")
        if self.min_top_m > self.max_top_m:
            raise ValueError("need min_top_m <= max_top_m")
        if not 0.0 <= self.split_valley_ratio <= 1.0:
            raise ValueError("split_valley_ratio must lie in [0, 1]")
        for name in ("min_cell_points", "min_cluster_points"):
            value = getattr(self, name)
            if int(value) != value or value < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {value!r}")


SHIPPED_VERIFIER = Path(__file__).parent / "assets" / "detector_verifier.json"
SHIPPED_APPEARANCE_VERIFIER = Path(__file__).parent / "assets" / "detector_appearance_verifier.json"


def verifier_path(detect: DetectConfig) -> Path | None:
    """The verifier file of ``[detect] verifier`` ("shipped": :data:`SHIPPED_VERIFIER`), or None
    when it is off."""
    name = detect.verifier.strip()
    if not name or name.lower() == "none":
        return None
    return SHIPPED_VERIFIER if name.lower() == "shipped" else Path(name)


SHIPPED_BOX_CORRECTION = Path(__file__).parent / "assets" / "detector_box_correction.json"


def box_correction_path(detect: DetectConfig) -> Path | None:
    """The file of ``[detect] box_correction`` ("shipped": :data:`SHIPPED_BOX_CORRECTION`), or
    None when it is off."""
    name = detect.box_correction.strip()
    if not name or name.lower() == "none":
        return None
    return SHIPPED_BOX_CORRECTION if name.lower() == "shipped" else Path(name)


def appearance_verifier_path(detect: DetectConfig) -> Path | None:
    """The verifier file of ``[detect] appearance_verifier`` ("shipped":
    :data:`SHIPPED_APPEARANCE_VERIFIER`), or None when it is off."""
    name = detect.appearance_verifier.strip()
    if not name or name.lower() == "none":
        return None
    return SHIPPED_APPEARANCE_VERIFIER if name.lower() == "shipped" else Path(name)


def smc_for_variant(smc: SMCConfig, variant: str) -> SMCConfig:
    """The sampler settings ``variant`` runs with: a refining variant turns ``refine`` on.

    The one place of this rule: :attr:`Config.sampler` applies it however the config is built
    (TOML, overrides, the constructor, ``dataclasses.replace``), and the benchmark applies it to
    its per-variant sampler.
    """
    if variant in REFINING_VARIANTS and not smc.refine:
        return dataclasses.replace(smc, refine=True)
    return smc


@dataclasses.dataclass(frozen=True)
class Config:
    stereo: StereoConfig = StereoConfig()  # section [stereo]
    scene: SceneConfig = SceneConfig()  # section [scene]
    shape: ShapeConfig = ShapeConfig()  # section [shape]
    energy: EnergyConfig = EnergyConfig()  # section [energy]
    smc: SMCConfig = SMCConfig()  # section [smc]
    cnn: CNNConfig = CNNConfig()  # section [cnn]
    detect: DetectConfig = DetectConfig()  # section [detect]
    seed: int = 0  # PRNG seed of the sampler: the same seed gives the same result

    @property
    def sampler(self) -> SMCConfig:
        """The sampler settings this config runs with: ``[smc]`` with the variant's rule applied
        (``full_refine`` refines even where ``[smc] refine`` is false; :func:`smc_for_variant`).
        Read this, not ``smc``, wherever the sampler runs: ``smc.refine`` is the explicit request
        to refine any variant, so replacing the variant of a config never leaves its refinement
        behind."""
        return smc_for_variant(self.smc, self.energy.variant)


def _check_type(value: Any, annotation: Any) -> bool:
    if annotation is float:
        return isinstance(value, int | float) and not isinstance(value, bool)
    if annotation is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if annotation is bool:
        return isinstance(value, bool)
    if annotation is str:
        return isinstance(value, str)
    origin = typing.get_origin(annotation)
    if origin in (typing.Union, types.UnionType):
        return any(_check_type(value, arg) for arg in typing.get_args(annotation))
    if origin is tuple:
        return isinstance(value, list | tuple)
    return True


def from_dict(cls, data: dict, source: str | Path | None = None, prefix: str = ""):
    """Builds the dataclass ``cls`` from a nested dict, validating keys, types and values."""
    if not isinstance(data, dict):
        raise InputError(
            source, f"[{prefix or 'root'}]: expected a table, got {type(data).__name__}"
        )
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    kwargs = {}
    for key, value in data.items():
        dotted = f"{prefix}.{key}" if prefix else key
        if key not in fields:
            known = ", ".join(sorted(fields))
            raise InputError(source, f"unknown key {_show(dotted)} (known here: {known})")
        hint = hints[key]
        if dataclasses.is_dataclass(hint):
            kwargs[key] = from_dict(hint, value, source, dotted)
            continue
        if not _check_type(value, hint):
            raise InputError(
                source,
                f"{_show(dotted)}: expected {getattr(hint, '__name__', hint)}, "
                f"got {type(value).__name__} {value!r}",
            )
        kwargs[key] = float(value) if hint is float else value
    try:
        return cls(**kwargs)
    except ValueError as exc:
        raise InputError(source, f"[{prefix or 'root'}]: {exc}") from None


def _show(dotted: str) -> str:
    section, _, key = dotted.rpartition(".")
    return f"[{section}].{key}" if section else dotted


def _read_toml(path: Path, what: str) -> dict:
    if not path.is_file():
        raise InputError(path, f"{what} does not exist")
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise InputError(path, f"not valid TOML: {exc}") from None


def load_config(path: str | Path | None = None, overrides: dict | None = None) -> Config:
    """Loads a TOML config (None: defaults), then applies ``overrides`` (a nested dict)."""
    data: dict = {} if path is None else _read_toml(Path(path), "config file")
    for section, values in (overrides or {}).items():
        if isinstance(values, dict):
            data.setdefault(section, {}).update(values)
        else:
            data[section] = values
    return from_dict(Config, data, path)


def energy_weights_overrides(path: str | Path) -> dict:
    """``{"energy": {w_*: value}}`` read from the ``[energy]`` section of a weights file (e.g.
    the output of ``vehrecon learn-weights``); anything else in the file is an error, so that a
    weights file cannot change a run's variant, sampler or data unnoticed."""
    path = Path(path)
    data = _read_toml(path, "energy weights file")
    energy = data.get("energy")
    if set(data) != {"energy"} or not isinstance(energy, dict) or not energy:
        raise InputError(path, "an energy weights file holds an [energy] section only")
    extra = sorted(set(energy) - set(WEIGHT_FIELDS))
    if extra:
        raise InputError(path, f"[energy] may set only {', '.join(WEIGHT_FIELDS)}; got {extra}")
    return {"energy": dict(energy)}


def to_dict(config) -> dict:
    return dataclasses.asdict(config)


def dumps_toml(config: Config) -> str:
    """Writes a config back as TOML (flat sections of scalars), for storing beside results."""
    lines = []
    top = {k: v for k, v in to_dict(config).items() if not isinstance(v, dict)}
    for key, value in top.items():
        lines.append(f"{key} = {toml_value(value)}")
    for section, values in to_dict(config).items():
        if isinstance(values, dict):
            lines.append(f"\n[{section}]")
            lines.extend(f"{k} = {toml_value(v)}" for k, v in values.items())
    return "\n".join(lines) + "\n"


def toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, list | tuple):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    return repr(value)
