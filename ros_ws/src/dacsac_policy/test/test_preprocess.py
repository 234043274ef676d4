"""Depth image decoding, cleaning, downsampling and the heading state."""

import math

import numpy as np
import pytest
from dacsac_policy.preprocess import ImageError, decode_depth_image, depth_to_input, heading_state


def test_decode_32fc1_with_row_padding_and_no_return():
    img = np.array([[1.0, np.nan, 3.0], [np.inf, 0.0, 12.0]], dtype="<f4")
    padded = np.zeros((2, 4), dtype="<f4")
    padded[:, :3] = img
    out = decode_depth_image("32FC1", 2, 3, 16, padded.tobytes(), max_range_m=10.0)
    assert out.dtype == np.float32
    np.testing.assert_array_equal(out, [[1.0, 10.0, 3.0], [10.0, 10.0, 10.0]])


def test_decode_16uc1_millimetres_and_big_endian():
    mm = np.array([[1500, 0], [250, 65535]], dtype=">u2")
    out = decode_depth_image("16UC1", 2, 2, 4, mm.tobytes(), is_bigendian=True, max_range_m=20.0)
    np.testing.assert_allclose(out, [[1.5, 20.0], [0.25, 20.0]], rtol=1e-6)


@pytest.mark.parametrize(
    ("encoding", "h", "w", "step", "nbytes", "needle"),
    [
        ("rgb8", 2, 2, 6, 12, "unsupported"),
        ("32FC1", 0, 2, 8, 0, "positive"),
        ("32FC1", 2, 2, 4, 8, "shorter"),
        ("32FC1", 2, 2, 10, 20, "multiple"),
        ("32FC1", 2, 2, 8, 15, "expected step"),
        ("16UC1", 2, 2, 4, 9, "expected step"),
    ],
)
def test_decode_errors_name_the_reason(encoding, h, w, step, nbytes, needle):
    with pytest.raises(ImageError, match=needle):
        decode_depth_image(encoding, h, w, step, bytes(nbytes))


def test_depth_to_input_block_mean_and_area():
    d = np.arange(64 * 64, dtype=np.float32).reshape(64, 64) % 7 + 1.0
    x = depth_to_input(d, 32, 10.0)
    assert x.shape == (1, 32, 32) and x.dtype == np.float32
    expect = d.reshape(32, 2, 32, 2).mean(axis=(1, 3)) / 10.0
    np.testing.assert_allclose(x[0], expect, rtol=1e-6)
    odd = depth_to_input(np.full((1, 48, 80), 5.0, dtype=np.float32), 32, 10.0)
    np.testing.assert_allclose(odd, 0.5, rtol=1e-6)
    nan = np.full((64, 64), np.nan, dtype=np.float32)
    np.testing.assert_allclose(depth_to_input(nan, 32, 10.0), 1.0)
    with pytest.raises(ImageError):
        depth_to_input(np.zeros((2, 8, 8)), 32, 10.0)


def test_heading_state_convention():
    c, s = heading_state(0.0, 0.0, 0.0, 10.0, 0.0)
    assert (c, s) == pytest.approx((1.0, 0.0))
    c, s = heading_state(0.0, 0.0, 0.0, 0.0, 5.0)  # goal to the left
    assert (c, s) == pytest.approx((0.0, 1.0), abs=1e-12)
    c, s = heading_state(1.0, 1.0, math.pi / 2, 1.0, 0.0)  # facing +y, goal behind
    assert (c, s) == pytest.approx((-1.0, 0.0), abs=1e-12)
