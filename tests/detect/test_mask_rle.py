from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from vehrecon_jax.detect.mask_rle import (
    counts_to_string,
    decode_mask,
    encode_counts,
    encode_mask,
    string_to_counts,
)
from vehrecon_jax.errors import InputError

# pycocotools.mask.encode outputs for a 25x25 mask with mask[a:b, a:b] = 1 (as recorded in the
# pytorchcocotools test-suite, which checks against pycocotools)
PYCOCOTOOLS = [(0, 5, "05d00000000d?"), (5, 10, "R45d00000000b;"), (20, 25, "X`05d00000000")]


@pytest.mark.parametrize(("start", "stop", "counts"), PYCOCOTOOLS)
def test_matches_pycocotools(start, stop, counts):
    mask = np.zeros((25, 25), dtype=bool)
    mask[start:stop, start:stop] = True
    assert encode_mask(mask) == {"size": [25, 25], "counts": counts}
    np.testing.assert_array_equal(decode_mask({"size": [25, 25], "counts": counts}), mask)


def test_column_major_runs_start_with_zeros():
    mask = np.array([[1, 0], [1, 1]], dtype=bool)  # column-major: 1 1 0 1
    assert encode_counts(mask) == [0, 2, 1, 1]
    assert counts_to_string([5, 2, 2, 2, 5]) == "52203"
    assert string_to_counts("52203") == [5, 2, 2, 2, 5]
    np.testing.assert_array_equal(decode_mask({"size": [2, 2], "counts": [0, 2, 1, 1]}), mask)


@given(hnp.arrays(bool, hnp.array_shapes(min_dims=2, max_dims=2, min_side=1, max_side=40)))
def test_round_trip(mask):
    np.testing.assert_array_equal(decode_mask(encode_mask(mask)), mask)


@given(st.lists(st.integers(0, 10**6), min_size=1, max_size=30))
def test_string_code_round_trip(counts):
    assert string_to_counts(counts_to_string(counts)) == counts


def test_bad_rle_is_named():
    with pytest.raises(InputError, match="sum to"):
        decode_mask({"size": [2, 2], "counts": [1, 2]})
    with pytest.raises(InputError, match="size must be"):
        decode_mask({"size": [0, 2], "counts": [0]})
    with pytest.raises(InputError, match="invalid character"):
        decode_mask({"size": [2, 2], "counts": "4 "})
    with pytest.raises(InputError, match="ends inside"):
        string_to_counts("a")  # 'a' - 48 = 49 has the continuation bit
    with pytest.raises(InputError, match="'size'"):
        decode_mask([1, 2])


# pycocotools' own Cython code trips numpy 2's copy-keyword deprecation; not ours to fix
@pytest.mark.filterwarnings("ignore:__array__ implementation doesn't accept a copy keyword")
@given(hnp.arrays(bool, hnp.array_shapes(min_dims=2, max_dims=2, min_side=1, max_side=60)))
def test_against_the_coco_api_itself(mask):
    """pycocotools (the COCO API's C codec, a dev extra) encodes the same string and decodes
    ours to the same pixels."""
    from pycocotools import mask as coco_mask

    theirs = coco_mask.encode(np.asfortranarray(mask.astype(np.uint8)))
    ours = encode_mask(mask)
    assert ours["counts"] == theirs["counts"].decode("ascii")
    assert ours["size"] == [int(v) for v in theirs["size"]]
    decoded = coco_mask.decode({"size": ours["size"], "counts": ours["counts"].encode("ascii")})
    np.testing.assert_array_equal(decoded.astype(bool), mask)
    np.testing.assert_array_equal(decode_mask(ours), mask)
