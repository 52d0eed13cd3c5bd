"""Writers of PyTorch's two ``.pth`` formats, for the weight-import tests, without PyTorch.

They emit what ``torch.save(state_dict, f)`` writes for float32 tensors: a protocol-2 pickle of an
``OrderedDict`` whose values are ``torch._utils._rebuild_tensor_v2(storage, offset, size, stride,
requires_grad, backward_hooks)`` calls with the storage as the persistent id
``("storage", torch.FloatStorage, key, "cpu", numel)``; the zip format puts the pickle in
``archive/data.pkl`` and each storage's raw little-endian bytes in ``archive/data/<key>``, the
legacy format writes magic number, protocol version, system info, the pickle, the storage keys
and then each storage as an int64 element count followed by its bytes. The torch globals are
stand-ins registered under torch's module names only while writing.
"""

from __future__ import annotations

import collections
import contextlib
import io
import pickle
import struct
import sys
import types
import zipfile

import numpy as np

LEGACY_MAGIC = 0x1950A86A20F9469CFC6C


@contextlib.contextmanager
def _fake_torch():
    saved = {name: sys.modules.get(name) for name in ("torch", "torch._utils")}
    torch = types.ModuleType("torch")
    utils = types.ModuleType("torch._utils")

    class FloatStorage:
        pass

    FloatStorage.__module__, FloatStorage.__qualname__ = "torch", "FloatStorage"

    def _rebuild_tensor_v2(*args):  # pragma: no cover - never called while writing
        raise AssertionError

    _rebuild_tensor_v2.__module__ = "torch._utils"
    _rebuild_tensor_v2.__qualname__ = "_rebuild_tensor_v2"
    torch.FloatStorage = FloatStorage
    torch._utils = utils
    utils._rebuild_tensor_v2 = _rebuild_tensor_v2
    sys.modules["torch"], sys.modules["torch._utils"] = torch, utils
    try:
        yield FloatStorage, _rebuild_tensor_v2
    finally:
        for name, module in saved.items():
            if module is None:
                sys.modules.pop(name, None)
            else:
                sys.modules[name] = module


class _Tensor:
    def __init__(self, key, array):
        self.key, self.array = key, np.ascontiguousarray(array, dtype="<f4")


def _pickle_state(tensors, storage_cls, rebuild, legacy: bool) -> bytes:
    class Writer(pickle.Pickler):
        def persistent_id(self, obj):
            if isinstance(obj, _Storage):
                pid = ("storage", storage_cls, obj.key, "cpu", obj.numel)
                return pid + (None,) if legacy else pid
            return None

        def reducer_override(self, obj):
            if isinstance(obj, _Tensor):
                a = obj.array
                strides = tuple(s // a.itemsize for s in a.strides)
                args = (
                    _Storage(obj.key, a.size),
                    0,
                    a.shape,
                    strides,
                    False,
                    collections.OrderedDict(),
                )
                return rebuild, args
            return NotImplemented

    buffer = io.BytesIO()
    Writer(buffer, protocol=2).dump(collections.OrderedDict(tensors))
    return buffer.getvalue()


class _Storage:
    def __init__(self, key, numel):
        self.key, self.numel = key, numel


def save_zip(path, state: dict[str, np.ndarray], archive: str = "archive") -> None:
    tensors = [(name, _Tensor(str(i), a)) for i, (name, a) in enumerate(state.items())]
    with _fake_torch() as (storage_cls, rebuild):
        data = _pickle_state(tensors, storage_cls, rebuild, legacy=False)
    with zipfile.ZipFile(path, "w", zipfile.ZIP_STORED) as z:
        z.writestr(f"{archive}/data.pkl", data)
        z.writestr(f"{archive}/byteorder", "little")
        for _, t in tensors:
            z.writestr(f"{archive}/data/{t.key}", t.array.tobytes())
        z.writestr(f"{archive}/version", "3\n")


def save_legacy(path, state: dict[str, np.ndarray]) -> None:
    tensors = [(name, _Tensor(str(100 + i), a)) for i, (name, a) in enumerate(state.items())]
    with _fake_torch() as (storage_cls, rebuild):
        data = _pickle_state(tensors, storage_cls, rebuild, legacy=True)
    sys_info = {
        "protocol_version": 1001,
        "little_endian": True,
        "type_sizes": {"short": 2, "int": 4, "long": 4},
    }
    with open(path, "wb") as f:
        pickle.dump(LEGACY_MAGIC, f, protocol=2)
        pickle.dump(1001, f, protocol=2)
        pickle.dump(sys_info, f, protocol=2)
        f.write(data)
        pickle.dump([t.key for _, t in tensors], f, protocol=2)
        for _, t in tensors:
            f.write(struct.pack("<q", t.array.size))
            f.write(t.array.tobytes())
