"""The learned shape model as one file (compressed npz) and its loader.

An asset holds everything :class:`~vehrecon_jax.shape.model.ShapeModel` needs for any number of
components up to the stored ones: the mean, the unit eigenvectors and sigmas, the per-type mean
shapes (type modes are recomputed for the requested n_s by Eq. ASMModeLearning), the topology
(faces, wireframe with sides and crease/semantic tags, appearance keypoints, names, mirror map),
the visibility table of the mean shape, and ``provenance`` (a JSON string: sources, command,
version, date). Array keys are listed in ``REQUIRED_KEYS``.
"""

from __future__ import annotations

import io
import json
from importlib import resources
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from vehrecon_jax.data.atomic import atomic_write_bytes
from vehrecon_jax.errors import InputError
from vehrecon_jax.shape import topology as topo
from vehrecon_jax.shape.asm import AsmFit, type_modes
from vehrecon_jax.shape.model import ShapeModel
from vehrecon_jax.shape.visibility import visibility_table

TEMPLATE_ASSET = "template_asm.npz"
CAD_ASSET = "cad_asm.npz"
FORMAT_VERSION = 1

REQUIRED_KEYS = (
    "format_version",
    "mean",
    "components",
    "sigmas",
    "type_names",
    "type_means",
    "type_counts",
    "faces",
    "appearance",
    "edges",
    "edge_sides",
    "edge_semantic",
    "keypoint_names",
    "mirror",
    "visibility_keypoints",
    "visibility_edges",
    "elevations",
    "provenance",
)


def packaged_asset(name: str = TEMPLATE_ASSET) -> Path:
    """Path of a model asset shipped in ``vehrecon_jax/assets``."""
    return Path(str(resources.files("vehrecon_jax") / "assets" / name))


def asset_arrays(
    fit: AsmFit, provenance: dict, max_components: int | None = None, extra: dict | None = None
) -> dict[str, np.ndarray]:
    """All arrays of an asset for ``fit``: topology from :mod:`topology`, sides and visibility
    computed on the (symmetrised) mean shape."""
    n = fit.n_components if max_components is None else min(max_components, fit.n_components)
    mean_sym = topo.symmetrize(fit.mean)
    vis_k, vis_e, elevations = visibility_table(mean_sym)
    arrays = {
        "format_version": np.int32(FORMAT_VERSION),
        "mean": fit.mean.astype(np.float32),
        "components": fit.components[:n].astype(np.float32),
        "sigmas": fit.sigmas[:n].astype(np.float32),
        "type_names": np.array(fit.type_names),
        "type_means": fit.type_means.astype(np.float32),
        "type_counts": np.asarray(fit.type_counts, np.int32),
        "faces": topo.FACES,
        "appearance": topo.APPEARANCE,
        "edges": topo.EDGES,
        "edge_sides": topo.edge_sides(mean_sym),
        "edge_semantic": topo.EDGE_SEMANTIC,
        "keypoint_names": np.array(topo.KEYPOINT_NAMES),
        "edge_names": np.array(topo.EDGE_NAMES),
        "mirror": topo.MIRROR,
        "visibility_keypoints": vis_k,
        "visibility_edges": vis_e,
        "elevations": elevations,
        "provenance": np.array(json.dumps(provenance, sort_keys=True)),
    }
    arrays.update(extra or {})
    return arrays


def save_asset(path: str | Path, arrays: dict[str, np.ndarray]) -> None:
    """Write an asset atomically (compressed npz)."""
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)
    atomic_write_bytes(path, buffer.getvalue())


def read_asset(path: str | Path) -> dict[str, np.ndarray]:
    """All arrays of an asset file; InputError if it is missing, unreadable or incomplete."""
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "shape model asset not found")
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {key: data[key] for key in data.files}
    except (OSError, ValueError) as exc:
        raise InputError(path, f"not a readable npz shape model ({exc})") from exc
    missing = [k for k in REQUIRED_KEYS if k not in arrays]
    if missing:
        raise InputError(path, f"shape model lacks {', '.join(missing)}")
    if int(arrays["format_version"]) != FORMAT_VERSION:
        raise InputError(path, f"format_version {int(arrays['format_version'])} unsupported")
    return arrays


def fit_from_arrays(arrays: dict[str, np.ndarray]) -> AsmFit:
    return AsmFit(
        mean=arrays["mean"].astype(np.float64),
        components=arrays["components"].astype(np.float64),
        sigmas=arrays["sigmas"].astype(np.float64),
        type_names=tuple(str(t) for t in arrays["type_names"]),
        type_means=arrays["type_means"].astype(np.float64),
        type_counts=arrays["type_counts"],
    )


def provenance(path: str | Path | None = None) -> dict:
    """The provenance record of an asset (default: the shipped template asset)."""
    arrays = read_asset(packaged_asset() if path is None else path)
    return json.loads(str(arrays["provenance"]))


def load_shape_model(path: str | Path | None = None, n_components: int = 3) -> ShapeModel:
    """The :class:`ShapeModel` with ``n_components`` components from an asset file.

    ``path`` None (or "") loads the template-learned default shipped with the package. Type
    modes are computed for exactly these components (Eq. ASMModeLearning).
    """
    path = packaged_asset() if path in (None, "") else Path(path)
    arrays = read_asset(path)
    available = len(arrays["sigmas"])
    if not 1 <= n_components <= available:
        raise InputError(path, f"n_components {n_components} not in 1..{available}")
    fit = fit_from_arrays(arrays)
    basis = fit.basis(n_components)
    modes = type_modes(fit.mean, basis, fit.type_means)
    return ShapeModel(
        mean=jnp.asarray(fit.mean, jnp.float32),
        basis=jnp.asarray(basis, jnp.float32),
        sigmas=jnp.asarray(fit.sigmas[:n_components], jnp.float32),
        faces=jnp.asarray(arrays["faces"], jnp.int32),
        appearance=jnp.asarray(arrays["appearance"], jnp.int32),
        edges=jnp.asarray(arrays["edges"], jnp.int32),
        edge_sides=jnp.asarray(arrays["edge_sides"], bool),
        edge_semantic=jnp.asarray(arrays["edge_semantic"], bool),
        type_modes=jnp.asarray(modes, jnp.float32),
        visibility_keypoints=jnp.asarray(arrays["visibility_keypoints"], bool),
        visibility_edges=jnp.asarray(arrays["visibility_edges"], bool),
        elevations=jnp.asarray(arrays["elevations"], jnp.float32),
        type_names=fit.type_names,
        keypoint_names=tuple(str(n) for n in arrays["keypoint_names"]),
    )


def load_shape_model_from_config(shape_config) -> ShapeModel:
    """:func:`load_shape_model` for a :class:`~vehrecon_jax.config.ShapeConfig`."""
    return load_shape_model(shape_config.asm_path or None, shape_config.n_components)
