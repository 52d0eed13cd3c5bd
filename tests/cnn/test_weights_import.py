"""Weight import from the two VGG19 distributions, on small files written in their exact formats.

The files have VGG19's 16-convolution layout with the narrow widths (so they are small) and
random values; the network they are loaded into has the same widths.
"""

from __future__ import annotations

import pickle

import jax
import numpy as np
import pytest

from tests.cnn import torch_format
from vehrecon_jax.cnn.model import NARROW_WIDTHS, VGG19_BLOCK_CONVS, architecture, init_variables
from vehrecon_jax.cnn.weights_import import (
    BATCH_NORM_EPS,
    KERAS_LAYERS,
    TORCH_FEATURE_INDICES,
    export_torch_layers,
    import_vgg19,
    read_torch_state_dict,
)
from vehrecon_jax.errors import InputError

WIDTHS = [w for w, n in zip(NARROW_WIDTHS, VGG19_BLOCK_CONVS, strict=False) for _ in range(n)]


def random_state_dict(seed=0) -> dict[str, np.ndarray]:
    """torchvision-style VGG19 ``features`` (narrow widths) plus a classifier entry."""
    rng = np.random.default_rng(seed)
    state, cin = {}, 3
    for index, width in zip(TORCH_FEATURE_INDICES, WIDTHS, strict=False):
        state[f"features.{index}.weight"] = rng.standard_normal((width, cin, 3, 3)).astype(
            np.float32
        )
        state[f"features.{index}.bias"] = rng.standard_normal(width).astype(np.float32)
        cin = width
    state["classifier.0.weight"] = rng.standard_normal((5, 7)).astype(np.float32)
    return state


@pytest.fixture(scope="module")
def variables():
    arch = architecture("narrow", 36, 7)
    return init_variables(arch, jax.random.key(0), 32)


@pytest.mark.parametrize("writer", [torch_format.save_zip, torch_format.save_legacy])
def test_torch_state_dict_round_trip(tmp_path, variables, writer):
    state = random_state_dict(1)
    path = tmp_path / "vgg19-0123abcd.pth"
    writer(path, state)
    read = read_torch_state_dict(path)
    assert set(read) == set(state)
    for key in state:
        np.testing.assert_array_equal(read[key], state[key])
    imported, preprocessing = import_vgg19(path, variables)
    assert preprocessing == "torchvision"
    exported = export_torch_layers(imported)
    for key, value in exported.items():
        np.testing.assert_array_equal(value, state[key])
    # Batch norms of the imported branch are the identity.
    bn = imported["params"]["input_branch"]["block2_conv1"]["bn"]
    stats = imported["batch_stats"]["input_branch"]["block2_conv1"]["bn"]
    assert np.all(np.asarray(bn["scale"]) == 1) and np.all(np.asarray(bn["bias"]) == 0)
    np.testing.assert_allclose(np.asarray(stats["var"]) + BATCH_NORM_EPS, 1.0)
    # Other branches are untouched.
    np.testing.assert_array_equal(
        imported["params"]["type_branch"]["head"]["kernel"],
        variables["params"]["type_branch"]["head"]["kernel"],
    )


def test_imported_kernel_computes_the_torch_convolution(tmp_path, variables):
    """OIHW -> HWIO keeps torch's cross-correlation (a spatially transposed kernel would not)."""
    state = random_state_dict(2)
    path = tmp_path / "vgg19-test.pth"
    torch_format.save_zip(path, state)
    imported, _ = import_vgg19(path, variables)
    kernel = imported["params"]["input_branch"]["block1_conv1"]["conv"]["kernel"]
    x = np.random.default_rng(3).standard_normal((1, 6, 7, 3)).astype(np.float32)
    ours = jax.lax.conv_general_dilated(
        x, kernel, (1, 1), "SAME", dimension_numbers=("NHWC", "HWIO", "NHWC")
    )
    w = state[
        "features.0.weight"
    ]  # (out, in, kh, kw), torch: out[o,y,x] = sum w[o,i,a,b] x[i,y+a-1,x+b-1]
    padded = np.pad(x[0], ((1, 1), (1, 1), (0, 0)))
    ref = np.zeros((6, 7, w.shape[0]))
    for a in range(3):
        for b in range(3):
            ref += padded[a : a + 6, b : b + 7] @ w[:, :, a, b].T
    np.testing.assert_allclose(np.asarray(ours[0]), ref, rtol=1e-4, atol=1e-4)


def test_keras_h5_round_trip(tmp_path, variables):
    h5py = pytest.importorskip("h5py")
    rng = np.random.default_rng(4)
    path = tmp_path / "vgg19_weights_tf_dim_ordering_tf_kernels_notop.h5"
    kernels = {}
    with h5py.File(path, "w") as f:  # the layout of Keras' save_weights (Keras 2 names)
        names = ["input_1"] + [
            n
            for b in range(5)
            for n in [f"block{b + 1}_conv{i + 1}" for i in range(VGG19_BLOCK_CONVS[b])]
            + [f"block{b + 1}_pool"]
        ]
        f.attrs["layer_names"] = [n.encode() for n in names]
        f.attrs["backend"] = b"tensorflow"
        f.attrs["keras_version"] = b"2.2.4"
        cin = 3
        it = iter(WIDTHS)
        for name in names:
            group = f.create_group(name)
            if "conv" not in name:
                group.attrs["weight_names"] = np.array([], dtype="S1")
                continue
            width = next(it)
            k = rng.standard_normal((3, 3, cin, width)).astype(np.float32)
            b = rng.standard_normal(width).astype(np.float32)
            wn = [f"{name}/kernel:0".encode(), f"{name}/bias:0".encode()]
            group.attrs["weight_names"] = wn
            group.create_dataset(wn[0].decode(), data=k)
            group.create_dataset(wn[1].decode(), data=b)
            kernels[name] = (k, b)
            cin = width
    imported, preprocessing = import_vgg19(path, variables)
    assert preprocessing == "caffe"
    branch = imported["params"]["input_branch"]
    for name in KERAS_LAYERS:
        k, b = kernels[name]
        if name == "block1_conv1":
            k = k[:, :, ::-1, :]  # BGR -> RGB input channels
        np.testing.assert_array_equal(branch[name]["conv"]["kernel"], k)
        np.testing.assert_array_equal(branch[name]["conv"]["bias"], b)


def test_width_mismatch_and_bad_files_raise_input_error(tmp_path, variables):
    path = tmp_path / "vgg19-a.pth"
    torch_format.save_zip(path, random_state_dict())
    wide = architecture("narrow", 36, 7, widths=(16, 16, 32, 64, 64))
    with pytest.raises(InputError, match="does not fit"):
        import_vgg19(path, init_variables(wide, jax.random.key(0), 32))
    junk = tmp_path / "vgg19-junk.pth"
    junk.write_bytes(b"not a pickle at all")
    with pytest.raises(InputError):
        read_torch_state_dict(junk)
    evil = tmp_path / "vgg19-evil.pth"
    with open(evil, "wb") as f:
        pickle.dump(torch_format.LEGACY_MAGIC, f, protocol=2)
        pickle.dump(1001, f, protocol=2)
        pickle.dump({}, f, protocol=2)
        f.write(b"\x80\x02cos\nsystem\nq\x00X\x04\x00\x00\x00trueq\x01\x85q\x02Rq\x03.")
    with pytest.raises(InputError, match="unsupported object os.system"):
        read_torch_state_dict(evil)
    with pytest.raises(InputError, match="missing"):
        incomplete = tmp_path / "vgg19-incomplete.pth"
        state = random_state_dict()
        del state["features.34.weight"]
        torch_format.save_zip(incomplete, state)
        import_vgg19(incomplete, variables)
