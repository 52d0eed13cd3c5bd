"""The multi-branch CNN of the paper ("Multi-branch CNN"), in flax.linen.

Input: an RGB crop of a detection box, bilinearly resized to ``S x S`` (paper: S = 224), values in
[0, 1], layout NHWC. Four parts:

**Input branch** (paper, "Input branch"): the VGG19 convolutional layout down to a 14x14 feature
map at S = 224: five blocks of (2, 2, 4, 4, 4) 3x3 convolutions with ReLU, 2x2/stride-2 max
pooling after blocks 1-4 (VGG19's pool5 is not part of the branch, so 224 / 2^4 = 14). The
``"vgg19"`` configuration has VGG19's widths (64, 128, 256, 512, 512) and can be initialised from
ImageNet weights (:mod:`vehrecon_jax.cnn.weights_import`); the ``"narrow"`` configuration has the
same topology with (8, 16, 32, 64, 64) filters, small enough to train on a CPU (the shipped
narrow weights are trained on 64 x 64 crops, ``docs/benchmarks.md``; the crop size is recorded
beside the weights and inference uses it). Every convolution
is followed by batch normalisation (paper, "Parameter setting and training"); for imported VGG19
weights the input branch's batch norms are set to the identity and the branch is frozen, as in the
paper, so the imported network computes exactly VGG19's features.

**Keypoint/wireframe branch** (paper, "Keypoint/Wireframe branch"): a decoder that mirrors the
encoder: four 2x2/stride-2 transposed convolutions back to S x S, each followed by concatenation
with the encoder's last feature map of that resolution (skip connection, U-Net style) and two 3x3
convolutions of that block's width. The head is one 3x3 convolution (1x1 in the narrow
configuration, where a 3x3 head would be the costliest layer) with C_A + 4 filters, i.e. the
paper's "C_A + 4 convolution layers" of one filter each, with a sigmoid: C_A appearance
keypoint heatmaps (channel c = ``shape_model.appearance[c]``) and the four wireframe-side heatmaps
(front, back, left, right; ``shape.model.SIDES``), each pixel in [0, 1].

**Viewpoint branch** (paper, "Viewpoint branch", detailed in Coenen et al. 2019,
"Probabilistic Vehicle Reconstruction Using a Multi-Task CNN", arXiv 2102.10681). Our reading:
the viewpoint azimuth vartheta (:mod:`vehrecon_jax.geometry.viewpoint`) is discretised into
*hierarchical* bins: level l has ``n_l`` equal bins over [0, 2 pi) (default 8, 16, 32, 64 bins of
45, 22.5, 11.25 and 5.625 degrees), each level refining the previous one, with all levels' bin
edges starting at 0 so that every fine bin lies inside exactly one bin of each coarser level (bin
``b`` of level l covers ``[b, b+1) 2 pi / n_l``, the convention of
:class:`vehrecon_jax.energy.observation.Observation`). One softmax classification head per level
sits on shared layers (two 3x3 convolutions, max pooling, two fully connected layers with dropout
0.5). Coarse heads are easy to learn, fine heads are precise; the *probabilistic averaging layer*
merges them into one distribution over the finest bins: each level's distribution is spread
uniformly over the fine bins its bins contain, and the L spread distributions are averaged::

    Pi(b) = (1/L) sum_l p_l(parent_l(b)) * n_l / n_fine

so ``Pi`` is a mixture of distributions and sums to 1 exactly. Each head is trained with the
cross-entropy of its own level's class (the loss in :mod:`vehrecon_jax.cnn.train`). The 2019 paper
does not print its level sizes in any copy we could read, so the sizes are a configuration field
(``CNNConfig.viewpoint_levels``); what we keep from it is the coarse-to-fine nesting and the
averaging of the heads' probabilities into the finest resolution.

**Vehicle type branch** (paper, "Vehicle type branch"): four 3x3 convolutions, one max pooling,
two fully connected layers with dropout 0.5 and a softmax over the shape model's types.

The paper does not give the widths of its task branches; ours are the last encoder width for the
convolutions and ``fc_width`` (1024 for vgg19, 64 for narrow) for the fully connected layers.
Initialisation of all layers is He normal (paper: *He* initialiser).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import NamedTuple

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np

#: VGG19's convolutions per block (configuration "E" of Simonyan & Zisserman).
VGG19_BLOCK_CONVS = (2, 2, 4, 4, 4)
VGG19_WIDTHS = (64, 128, 256, 512, 512)
NARROW_WIDTHS = (8, 16, 32, 64, 64)
N_SIDES = 4

#: Input normalisations: ``"centre"`` (x - 0.5, for training from scratch), ``"torchvision"``
#: (ImageNet mean/std on [0, 1] RGB), ``"caffe"`` (Keras VGG19: 255 x minus the ImageNet mean;
#: the importer reorders the first kernel from BGR to RGB so the input stays RGB).
PREPROCESSING = ("centre", "torchvision", "caffe")
_IMAGENET_MEAN = (0.485, 0.456, 0.406)
_IMAGENET_STD = (0.229, 0.224, 0.225)
_CAFFE_MEAN_RGB = (123.68, 116.779, 103.939)

he_normal = nn.initializers.variance_scaling(2.0, "fan_in", "normal")


@dataclasses.dataclass(frozen=True)
class Architecture:
    """Static description of one network (hashable; stored beside the weights).

    Attributes:
      widths: filters of the five encoder blocks (the decoder mirrors blocks 1-4).
      block_convs: convolutions per encoder block (VGG19: 2, 2, 4, 4, 4).
      fc_width: units of the fully connected layers of the viewpoint and type branches.
      n_keypoints: C_A, number of appearance keypoint heatmaps.
      n_types: number of vehicle types.
      viewpoint_levels: bins per hierarchy level, coarse to fine, each dividing the next.
      dropout_rate: dropout of the fully connected layers (paper: 0.5).
      preprocessing: one of :data:`PREPROCESSING`.
      head_kernel: kernel size of the heatmap head (paper default 3; the narrow configuration
        uses 1: at full resolution the 3x3 head with C_A + 4 filters is its costliest layer).
      input_channels: 3 (RGB, the paper) or 4 (RGB and the relative-depth channel of
        :mod:`vehrecon_jax.cnn.depth_channel`, beyond the paper).
      fc_batch_norm: batch norm between each fully connected layer and its ReLU. Without it,
        training from scratch with Adam at 1e-3 killed every ReLU of the first FC layer of the
        viewpoint branch within a few hundred steps (all pre-activations negative for every input,
        so the heads could only learn the class prior); the paper uses batch norm throughout.
    """

    widths: tuple[int, ...] = NARROW_WIDTHS
    block_convs: tuple[int, ...] = VGG19_BLOCK_CONVS
    fc_width: int = 64
    n_keypoints: int = 36
    n_types: int = 7
    viewpoint_levels: tuple[int, ...] = (8, 16, 32, 64)
    dropout_rate: float = 0.5
    preprocessing: str = "centre"
    head_kernel: int = 3
    fc_batch_norm: bool = True
    input_channels: int = 3

    def __post_init__(self):
        if len(self.widths) != 5 or len(self.block_convs) != 5:
            raise ValueError("the input branch has five blocks (VGG19 layout)")
        levels = tuple(int(n) for n in self.viewpoint_levels)
        if not levels or any(b % a for a, b in zip(levels[:-1], levels[1:], strict=False)):
            raise ValueError(f"viewpoint_levels must each divide the next, got {levels}")
        if self.preprocessing not in PREPROCESSING:
            raise ValueError(f"preprocessing must be one of {PREPROCESSING}")
        if self.input_channels not in (3, 4):
            raise ValueError(f"input_channels must be 3 or 4, got {self.input_channels}")
        object.__setattr__(self, "viewpoint_levels", levels)
        object.__setattr__(self, "widths", tuple(int(w) for w in self.widths))
        object.__setattr__(self, "block_convs", tuple(int(c) for c in self.block_convs))

    @property
    def n_viewpoint_bins(self) -> int:
        return self.viewpoint_levels[-1]

    @property
    def n_heatmaps(self) -> int:
        return self.n_keypoints + N_SIDES


def architecture(
    width: str, n_keypoints: int, n_types: int, viewpoint_levels=(8, 16, 32, 64), **overrides
) -> Architecture:
    """The ``"vgg19"`` or ``"narrow"`` architecture for a shape model's C_A and types."""
    if width == "vgg19":
        base = dict(widths=VGG19_WIDTHS, fc_width=1024)
    elif width == "narrow":
        base = dict(widths=NARROW_WIDTHS, fc_width=64, head_kernel=1)
    else:
        raise ValueError(f"width must be 'vgg19' or 'narrow', got {width!r}")
    base.update(n_keypoints=n_keypoints, n_types=n_types, viewpoint_levels=tuple(viewpoint_levels))
    base.update(overrides)
    return Architecture(**base)


class Outputs(NamedTuple):
    """Network outputs for a batch of B crops of size S.

    heatmap_logits: (B, S, S, C_A + 4) pre-sigmoid; heatmaps: their sigmoid in [0, 1]
      (channels: C_A keypoints, then front, back, left, right).
    viewpoint_level_logits: one (B, n_l) array per hierarchy level.
    viewpoint_probs: (B, n_fine) the averaged distribution Pi_vartheta (sums to 1).
    type_logits, type_probs: (B, T).
    """

    heatmap_logits: jnp.ndarray
    heatmaps: jnp.ndarray
    viewpoint_level_logits: tuple[jnp.ndarray, ...]
    viewpoint_probs: jnp.ndarray
    type_logits: jnp.ndarray
    type_probs: jnp.ndarray


def preprocess(images: jnp.ndarray, mode: str) -> jnp.ndarray:
    """Maps [0, 1] RGB crops to the input normalisation of ``mode`` (see :data:`PREPROCESSING`).

    A fourth channel (the encoded relative depth ``(D + 1) / 2`` of
    :mod:`vehrecon_jax.cnn.depth_channel`) becomes ``D = 2 x - 1`` in [-1, 1] whatever the mode.
    """
    if images.shape[-1] == 4:
        rgb = preprocess(images[..., :3], mode)
        return jnp.concatenate([rgb, 2.0 * images[..., 3:] - 1.0], axis=-1)
    if mode == "centre":
        return images - 0.5
    if mode == "torchvision":
        return (images - jnp.asarray(_IMAGENET_MEAN)) / jnp.asarray(_IMAGENET_STD)
    if mode == "caffe":
        return 255.0 * images - jnp.asarray(_CAFFE_MEAN_RGB)
    raise ValueError(f"unknown preprocessing {mode!r}")


def average_viewpoint_levels(level_probs: Sequence[jnp.ndarray], n_fine: int) -> jnp.ndarray:
    """The probabilistic averaging layer: ``Pi(b) = (1/L) sum_l p_l(parent_l(b)) n_l / n_fine``.

    ``level_probs[l]`` is (..., n_l), each summing to 1, with n_l dividing n_fine; the result
    (..., n_fine) sums to 1. Bin b of the fine level lies in bin ``b // (n_fine / n_l)`` of level l.
    """
    spread = []
    for probs in level_probs:
        children = n_fine // probs.shape[-1]
        spread.append(jnp.repeat(probs, children, axis=-1) / children)
    return jnp.mean(jnp.stack(spread, axis=0), axis=0)


def viewpoint_bin(angle, n_bins: int):
    """Bin index of an azimuth (radians) among ``n_bins`` equal bins starting at 0."""
    fraction = jnp.mod(angle, 2 * jnp.pi) / (2 * jnp.pi)
    return jnp.clip(jnp.floor(fraction * n_bins).astype(jnp.int32), 0, n_bins - 1)


def viewpoint_bin_centres(n_bins: int) -> jnp.ndarray:
    """(n_bins,) bin centres ``(b + 1/2) 2 pi / n_bins``."""
    return (jnp.arange(n_bins) + 0.5) * (2 * jnp.pi / n_bins)


def most_likely_viewpoint(viewpoint_probs: jnp.ndarray) -> jnp.ndarray:
    """Centre of the most probable fine bin, radians in [0, 2 pi)."""
    n_bins = viewpoint_probs.shape[-1]
    return viewpoint_bin_centres(n_bins)[jnp.argmax(viewpoint_probs, axis=-1)]


class ConvBN(nn.Module):
    """3x3 convolution (He init) + batch norm + ReLU."""

    features: int

    @nn.compact
    def __call__(self, x, train: bool):
        x = nn.Conv(self.features, (3, 3), padding="SAME", kernel_init=he_normal, name="conv")(x)
        x = nn.BatchNorm(use_running_average=not train, momentum=0.9, name="bn")(x)
        return nn.relu(x)


def max_pool(x):
    return nn.max_pool(x, (2, 2), strides=(2, 2))


class InputBranch(nn.Module):
    """VGG19 layout down to S/16: returns the 14x14 map (S = 224) and the skip features."""

    arch: Architecture

    @nn.compact
    def __call__(self, x, train: bool):
        skips = []
        blocks = zip(self.arch.widths, self.arch.block_convs, strict=True)
        for block, (width, n_convs) in enumerate(blocks):
            for i in range(n_convs):
                x = ConvBN(width, name=f"block{block + 1}_conv{i + 1}")(x, train)
            if block < 4:
                skips.append(x)
                x = max_pool(x)
        return x, skips


class KeypointWireframeBranch(nn.Module):
    """Decoder with skip connections back to S x S; C_A + 4 heatmap logits."""

    arch: Architecture

    @nn.compact
    def __call__(self, x, skips, train: bool):
        for level in reversed(range(4)):
            width = self.arch.widths[level]
            x = nn.ConvTranspose(
                width, (2, 2), strides=(2, 2), kernel_init=he_normal, name=f"up{level + 1}"
            )(x)
            x = jnp.concatenate([x, skips[level]], axis=-1)
            x = ConvBN(width, name=f"dec{level + 1}_conv1")(x, train)
            x = ConvBN(width, name=f"dec{level + 1}_conv2")(x, train)
        k = self.arch.head_kernel
        return nn.Conv(self.arch.n_heatmaps, (k, k), padding="SAME", name="head")(x)


class DenseBlock(nn.Module):
    """Two fully connected layers (ReLU) with dropout, on a flattened feature map."""

    width: int
    dropout_rate: float
    batch_norm: bool = True

    @nn.compact
    def __call__(self, x, train: bool):
        x = x.reshape(x.shape[0], -1)
        for i in range(2):
            x = nn.Dense(self.width, kernel_init=he_normal, name=f"fc{i + 1}")(x)
            if self.batch_norm:
                x = nn.BatchNorm(use_running_average=not train, momentum=0.9, name=f"bn{i + 1}")(x)
            x = nn.relu(x)
            x = nn.Dropout(self.dropout_rate, deterministic=not train)(x)
        return x


class ViewpointBranch(nn.Module):
    """Shared layers + one softmax head per hierarchy level (logits returned)."""

    arch: Architecture

    @nn.compact
    def __call__(self, x, train: bool):
        width = self.arch.widths[-1]
        for i in range(2):
            x = ConvBN(width, name=f"conv{i + 1}")(x, train)
        x = max_pool(x)
        x = DenseBlock(
            self.arch.fc_width, self.arch.dropout_rate, self.arch.fc_batch_norm, name="fc"
        )(x, train)
        return tuple(nn.Dense(n, name=f"head_{n}")(x) for n in self.arch.viewpoint_levels)


class TypeBranch(nn.Module):
    """Four convolutions, max pooling, two fully connected layers; type logits."""

    arch: Architecture

    @nn.compact
    def __call__(self, x, train: bool):
        width = self.arch.widths[-1]
        for i in range(4):
            x = ConvBN(width, name=f"conv{i + 1}")(x, train)
        x = max_pool(x)
        x = DenseBlock(
            self.arch.fc_width, self.arch.dropout_rate, self.arch.fc_batch_norm, name="fc"
        )(x, train)
        return nn.Dense(self.arch.n_types, name="head")(x)


class MultiBranchCNN(nn.Module):
    """The whole network: ``apply(variables, images, train)`` -> :class:`Outputs`.

    ``images``: (B, S, S, C) RGB in [0, 1] (C = 3), or RGB and encoded relative depth (C = 4,
    ``arch.input_channels``), S divisible by 16. With ``train=True`` batch norm
    uses batch statistics (pass ``mutable=["batch_stats"]``) and dropout needs a ``"dropout"``
    PRNG key.
    """

    arch: Architecture

    @nn.compact
    def __call__(self, images, train: bool = False):
        if images.shape[1] % 16 or images.shape[2] % 16:
            raise ValueError(f"crop size must be divisible by 16, got {images.shape[1:3]}")
        if images.shape[-1] != self.arch.input_channels:
            raise ValueError(
                f"the network takes {self.arch.input_channels} channels, got {images.shape[-1]}"
            )
        x = preprocess(images, self.arch.preprocessing)
        features, skips = InputBranch(self.arch, name="input_branch")(x, train)
        heatmap_logits = KeypointWireframeBranch(self.arch, name="keypoint_branch")(
            features, skips, train
        )
        level_logits = ViewpointBranch(self.arch, name="viewpoint_branch")(features, train)
        type_logits = TypeBranch(self.arch, name="type_branch")(features, train)
        level_probs = [jax.nn.softmax(logits, axis=-1) for logits in level_logits]
        viewpoint_probs = average_viewpoint_levels(level_probs, self.arch.n_viewpoint_bins)
        return Outputs(
            heatmap_logits=heatmap_logits,
            heatmaps=jax.nn.sigmoid(heatmap_logits),
            viewpoint_level_logits=level_logits,
            viewpoint_probs=viewpoint_probs,
            type_logits=type_logits,
            type_probs=jax.nn.softmax(type_logits, axis=-1),
        )


def init_variables(arch: Architecture, key: jax.Array, input_size: int = 224):
    """Fresh variables ``{"params", "batch_stats"}`` for crops of ``input_size``.

    Every kernel is drawn He-normal, ``N(0, 2 / fan_in)`` with ``fan_in`` the product of all but
    the last kernel axis (paper: *He* initialiser), biases and batch-norm offsets are 0, scales 1,
    running means 0 and variances 1. The structure comes from ``jax.eval_shape`` of flax's init and
    the values from NumPy seeded by the key's bits: jitting flax's own initialisers for ~100 layers
    costs about a minute of XLA compilation on a 2-core CPU, this takes milliseconds.
    """
    model = MultiBranchCNN(arch)
    dummy = jax.ShapeDtypeStruct((1, input_size, input_size, arch.input_channels), jnp.float32)
    shapes = jax.eval_shape(lambda x: model.init(jax.random.key(0), x, train=False), dummy)
    rng = np.random.default_rng(np.asarray(jax.random.key_data(key)).astype(np.uint64))

    def fill(path, leaf):
        name = str(getattr(path[-1], "key", path[-1]))
        shape = leaf.shape
        if name == "kernel":
            fan_in = int(np.prod(shape[:-1]))
            value = rng.standard_normal(shape) * np.sqrt(2.0 / fan_in)
        elif name in ("scale", "var"):
            value = np.ones(shape)
        else:  # bias, mean
            value = np.zeros(shape)
        return jnp.asarray(value, dtype=leaf.dtype)

    return jax.tree_util.tree_map_with_path(fill, shapes)


def with_input_channels(variables: dict, old: Architecture, channels: int) -> dict:
    """Variables of ``old`` for an input of ``channels`` channels: the first convolution's kernel
    gets zero weights for the added input channels, so the widened network computes exactly what
    ``old`` computed on the RGB channels until training moves those weights (fine-tuning an RGB
    network into an RGB + depth one)."""
    if channels == old.input_channels:
        return variables
    if channels < old.input_channels:
        raise ValueError(f"cannot narrow an input of {old.input_channels} to {channels} channels")
    params = jax.tree_util.tree_map(lambda x: x, variables["params"])  # a copy of the dicts
    first = params["input_branch"]["block1_conv1"]["conv"]
    kernel = np.asarray(first["kernel"])
    extra = np.zeros((*kernel.shape[:2], channels - kernel.shape[2], kernel.shape[3]), kernel.dtype)
    first["kernel"] = jnp.asarray(np.concatenate([kernel, extra], axis=2))
    return {**variables, "params": params}
