"""ImageNet VGG19 weights into the input branch (paper: "initialised from ... VGG19 ... frozen").

No pretrained network can be downloaded here, but a user who has one can initialise the
``"vgg19"`` configuration from either common distribution:

- **Keras** ``vgg19_weights_tf_dim_ordering_tf_kernels[_notop].h5`` (HDF5, read with the optional
  ``h5py``): layer groups ``block{b}_conv{i}`` listed in the root attribute ``layer_names``, each
  with a ``weight_names`` attribute naming its kernel (3, 3, in, out) and bias datasets (both the
  Keras 2 names ``block1_conv1/kernel:0`` and the Keras 1 names ``block1_conv1_W_1:0`` occur), at
  the file root or under ``model_weights`` for whole-model files. These weights expect Caffe
  preprocessing (BGR, 0-255, ImageNet mean subtracted): the first kernel's input channels are
  reversed so that the network takes RGB, and the architecture's ``preprocessing`` must be
  ``"caffe"``. Theano-ordered files (kernels (out, in, 3, 3), flipped) are rejected.
- **torchvision** ``vgg19-*.pth``: a pickled state dict with ``features.{n}.weight`` (out, in, 3,
  3) and ``features.{n}.bias``, n = 0, 2, 5, 7, 10, ..., 34 (every convolution of
  ``torchvision.models.vgg19``). Both of PyTorch's file formats are read without PyTorch: the zip
  format (``<name>/data.pkl`` with tensors as persistent ids into ``<name>/data/<key>`` raw storage
  files; PyTorch >= 1.6) and the legacy format (magic number, protocol, system info, the pickled
  object, the storage keys, then each storage as an int64 element count and its raw bytes; the
  format of the original ``vgg19-dcbb9e9d.pth``). The unpickler only admits the few globals
  a state dict uses (tensor rebuild functions, storage types, ``OrderedDict``), so a file cannot
  run code. Kernels are transposed from OIHW to flax's HWIO; preprocessing ``"torchvision"``.

The imported branch has batch norms after its convolutions (our architecture); they are set to
the identity (scale 1, offset 0, running mean 0, running variance 1 - eps), so the branch computes
exactly VGG19's features, and training should keep it frozen (``CNNConfig.freeze_input_branch``).
"""

from __future__ import annotations

import collections
import pickle
import struct
import zipfile
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from vehrecon_jax.cnn.model import VGG19_BLOCK_CONVS
from vehrecon_jax.errors import InputError

#: Keras layer names of the 16 convolutions, in order.
KERAS_LAYERS = tuple(
    f"block{b + 1}_conv{i + 1}" for b, n in enumerate(VGG19_BLOCK_CONVS) for i in range(n)
)
#: Indices of the 16 convolutions in ``torchvision.models.vgg19().features``.
TORCH_FEATURE_INDICES = (0, 2, 5, 7, 10, 12, 14, 16, 19, 21, 23, 25, 28, 30, 32, 34)
BATCH_NORM_EPS = 1e-5  # flax.linen.BatchNorm's default epsilon

_STORAGE_DTYPES = {
    "FloatStorage": np.float32,
    "DoubleStorage": np.float64,
    "HalfStorage": np.float16,
    "LongStorage": np.int64,
    "IntStorage": np.int32,
    "ShortStorage": np.int16,
    "CharStorage": np.int8,
    "ByteStorage": np.uint8,
    "BoolStorage": np.bool_,
}
LEGACY_MAGIC = 0x1950A86A20F9469CFC6C


class _StorageType:
    """Stands for ``torch.<Name>Storage`` in a pickle: only its element dtype matters."""

    def __init__(self, name: str):
        self.name = name
        self.dtype = np.dtype(_STORAGE_DTYPES[name])


class _StorageRef:
    """A storage of the legacy format, whose bytes come after the object pickle."""

    def __init__(self, key: str, view=None):
        self.key, self.view = key, view


class _DeferredTensor:
    def __init__(self, ref: _StorageRef, storage_offset, size, stride):
        self.ref, self.args = ref, (storage_offset, size, stride)

    def resolve(self, storages: dict[str, np.ndarray]) -> np.ndarray:
        storage = storages[self.ref.key]
        if self.ref.view is not None:  # (view key, offset, size) into a larger storage
            _, offset, view_size = self.ref.view
            storage = storage[int(offset) : int(offset) + int(view_size)]
        return _rebuild_tensor(storage, *self.args)


def _rebuild_tensor(storage, storage_offset, size, stride, *_):
    """``torch._utils._rebuild_tensor(_v2)``: a strided view of a flat storage, copied."""
    if isinstance(storage, _StorageRef):
        return _DeferredTensor(storage, storage_offset, size, stride)
    size, stride = tuple(int(s) for s in size), tuple(int(s) for s in stride)
    flat = np.asarray(storage)
    if not size:
        return flat[storage_offset].copy()
    needed = storage_offset + 1 + sum((n - 1) * s for n, s in zip(size, stride, strict=False))
    if needed > flat.size:
        raise ValueError("tensor extends beyond its storage")
    view = np.lib.stride_tricks.as_strided(
        flat[storage_offset:], shape=size, strides=tuple(s * flat.itemsize for s in stride)
    )
    return np.array(view)


def _rebuild_parameter(data, requires_grad=False, backward_hooks=None, *_):
    return data


_ALLOWED = {
    ("collections", "OrderedDict"): collections.OrderedDict,
    ("torch._utils", "_rebuild_tensor"): _rebuild_tensor,
    ("torch._utils", "_rebuild_tensor_v2"): _rebuild_tensor,
    ("torch._utils", "_rebuild_parameter"): _rebuild_parameter,
}


class _StateDictUnpickler(pickle.Unpickler):
    def __init__(self, file, load_storage, source):
        super().__init__(file)
        self._load_storage = load_storage
        self._source = source

    def find_class(self, module, name):
        if (module, name) in _ALLOWED:
            return _ALLOWED[(module, name)]
        if module == "torch" and name in _STORAGE_DTYPES:
            return _StorageType(name)
        raise InputError(self._source, f"unsupported object {module}.{name} in the pickle")

    def persistent_load(self, pid):
        if not isinstance(pid, tuple) or not pid or pid[0] != "storage":
            raise InputError(self._source, f"unexpected persistent id {pid!r}")
        storage_type, key = pid[1], str(pid[2])
        if not isinstance(storage_type, _StorageType):
            raise InputError(self._source, f"unsupported storage type {storage_type!r}")
        return self._load_storage(key, storage_type.dtype, pid[5] if len(pid) > 5 else None)


def read_torch_state_dict(path) -> dict[str, np.ndarray]:
    """The tensors of a PyTorch ``.pth`` state dict as NumPy arrays (no PyTorch needed)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "file does not exist")
    try:
        if zipfile.is_zipfile(path):
            state = _read_zip_format(path)
        else:
            state = _read_legacy_format(path)
    except (pickle.UnpicklingError, EOFError, struct.error, ValueError, KeyError) as exc:
        raise InputError(path, f"not a readable PyTorch state dict: {exc}") from None
    if not isinstance(state, dict):
        raise InputError(path, f"expected a state dict, found {type(state).__name__}")
    if "state_dict" in state and isinstance(state["state_dict"], dict):
        state = state["state_dict"]
    return {str(k): np.asarray(v) for k, v in state.items() if isinstance(v, np.ndarray)}


def _read_zip_format(path: Path):
    with zipfile.ZipFile(path) as archive:
        names = archive.namelist()
        pickles = [n for n in names if n.endswith("data.pkl")]
        if not pickles:
            raise InputError(path, "zip file without data.pkl (not a PyTorch file)")
        prefix = pickles[0][: -len("data.pkl")]

        def load_storage(key, dtype, view):
            return np.frombuffer(archive.read(f"{prefix}data/{key}"), dtype=dtype)

        with archive.open(pickles[0]) as handle:
            return _StateDictUnpickler(handle, load_storage, path).load()


def _read_legacy_format(path: Path):
    with open(path, "rb") as handle:
        # The three header pickles hold only ints and a dict of plain values.
        header = _StateDictUnpickler(handle, None, path)
        if header.load() != LEGACY_MAGIC:
            raise InputError(path, "neither a zip nor a legacy PyTorch file (bad magic number)")
        _StateDictUnpickler(handle, None, path).load()  # protocol version
        _StateDictUnpickler(handle, None, path).load()  # system info
        dtypes: dict[str, np.dtype] = {}

        def load_storage(key, dtype, view):
            dtypes[key] = np.dtype(dtype)
            return _StorageRef(key, view)

        state = _StateDictUnpickler(handle, load_storage, path).load()
        keys = _StateDictUnpickler(handle, None, path).load()
        storages = {}
        for key in keys:
            (numel,) = struct.unpack("<q", handle.read(8))
            dtype = dtypes[str(key)]
            data = handle.read(numel * dtype.itemsize)
            if len(data) != numel * dtype.itemsize:
                raise InputError(path, f"storage {key} is truncated")
            storages[str(key)] = np.frombuffer(data, dtype=dtype)
    if not isinstance(state, dict):
        return state
    return {
        k: (v.resolve(storages) if isinstance(v, _DeferredTensor) else v) for k, v in state.items()
    }


def torch_vgg19_layers(state: dict[str, np.ndarray], source) -> list[tuple[np.ndarray, ...]]:
    """16 (kernel HWIO, bias) pairs from a torchvision VGG19 state dict.

    Only the layout is checked here (3x3 kernels, one bias per filter); the widths are checked
    against the network by :func:`load_into_variables`.
    """
    layers = []
    for index in TORCH_FEATURE_INDICES:
        weight = state.get(f"features.{index}.weight")
        bias = state.get(f"features.{index}.bias")
        if weight is None or bias is None:
            raise InputError(
                source, f"features.{index}.weight/bias missing (not torchvision VGG19)"
            )
        if weight.ndim != 4 or weight.shape[2:] != (3, 3) or bias.shape != weight.shape[:1]:
            raise InputError(source, f"features.{index}.weight has shape {weight.shape}")
        layers.append(
            (np.transpose(weight, (2, 3, 1, 0)).astype(np.float32), bias.astype(np.float32))
        )
    return layers


def read_keras_vgg19(path) -> list[tuple[np.ndarray, np.ndarray]]:
    """16 (kernel HWIO with RGB input channels, bias) pairs from a Keras VGG19 ``.h5``."""
    path = Path(path)
    if not path.is_file():
        raise InputError(path, "file does not exist")
    try:
        import h5py
    except ImportError:
        raise InputError(path, "reading Keras .h5 weights needs h5py (pip install h5py)") from None
    try:
        with h5py.File(path, "r") as f:
            root = f["model_weights"] if "model_weights" in f else f
            layers = []
            for name in KERAS_LAYERS:
                if name not in root:
                    raise InputError(path, f"layer {name} missing (not a Keras VGG19 file)")
                group = root[name]
                names = [
                    n.decode() if isinstance(n, bytes) else str(n)
                    for n in group.attrs.get("weight_names", [])
                ]
                arrays = (
                    [np.asarray(group[n]) for n in names]
                    if names
                    else [np.asarray(group[k]) for k in group]
                )
                kernels = [a for a in arrays if a.ndim == 4]
                biases = [a for a in arrays if a.ndim == 1]
                if len(kernels) != 1 or len(biases) != 1:
                    raise InputError(path, f"layer {name}: expected one kernel and one bias")
                kernel, bias = kernels[0], biases[0]
                if kernel.shape[:2] != (3, 3) or kernel.shape[3] != bias.shape[0]:
                    raise InputError(
                        path,
                        f"layer {name}: kernel shape {kernel.shape}; only TensorFlow-ordered"
                        " (3, 3, in, out) files are supported",
                    )
                if name == KERAS_LAYERS[0]:
                    kernel = kernel[:, :, ::-1, :]  # BGR (Caffe) input channels -> RGB
                layers.append(
                    (np.ascontiguousarray(kernel, dtype=np.float32), bias.astype(np.float32))
                )
            return layers
    except OSError as exc:
        raise InputError(path, f"not a readable HDF5 file: {exc}") from None


def read_vgg19(path) -> tuple[list[tuple[np.ndarray, np.ndarray]], str]:
    """(layers, preprocessing) from a Keras ``.h5`` or a torchvision ``.pth`` file."""
    path = Path(path)
    if path.suffix.lower() in (".h5", ".hdf5", ".keras"):
        return read_keras_vgg19(path), "caffe"
    state = read_torch_state_dict(path)
    return torch_vgg19_layers(state, path), "torchvision"


def load_into_variables(layers, variables: dict, source="vgg19") -> dict:
    """Variables with the input branch's 16 convolutions set from ``layers``, batch norms identity.

    ``variables`` must belong to the ``"vgg19"`` architecture (VGG19 widths).
    """
    params = _unfreeze(variables["params"])
    stats = _unfreeze(variables["batch_stats"])
    branch, branch_stats = params["input_branch"], stats["input_branch"]
    for name, (kernel, bias) in zip(KERAS_LAYERS, layers, strict=False):
        conv = branch[name]["conv"]
        if conv["kernel"].shape != kernel.shape or conv["bias"].shape != bias.shape:
            raise InputError(
                source,
                f"{name}: file kernel {kernel.shape} does not fit the network's "
                f"{tuple(conv['kernel'].shape)} (use the vgg19 width)",
            )
        conv["kernel"] = jnp.asarray(kernel)
        conv["bias"] = jnp.asarray(bias)
        bn = branch[name]["bn"]
        bn["scale"] = jnp.ones_like(bn["scale"])
        bn["bias"] = jnp.zeros_like(bn["bias"])
        s = branch_stats[name]["bn"]
        s["mean"] = jnp.zeros_like(s["mean"])
        s["var"] = jnp.full_like(s["var"], 1.0 - BATCH_NORM_EPS)
    return {**variables, "params": params, "batch_stats": stats}


def import_vgg19(path, variables: dict) -> tuple[dict, str]:
    """(variables with imported input branch, the preprocessing the weights expect)."""
    layers, preprocessing = read_vgg19(path)
    return load_into_variables(layers, variables, path), preprocessing


def export_torch_layers(variables: dict) -> dict[str, np.ndarray]:
    """The input branch as a torchvision-style state dict (OIHW), e.g. to check a round trip."""
    out = {}
    branch = variables["params"]["input_branch"]
    for name, index in zip(KERAS_LAYERS, TORCH_FEATURE_INDICES, strict=False):
        conv = branch[name]["conv"]
        out[f"features.{index}.weight"] = np.transpose(np.asarray(conv["kernel"]), (3, 2, 0, 1))
        out[f"features.{index}.bias"] = np.asarray(conv["bias"])
    return out


def _unfreeze(tree):
    if isinstance(tree, dict) or hasattr(tree, "items"):
        return {k: _unfreeze(v) for k, v in tree.items()}
    return tree
