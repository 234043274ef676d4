"""Depth image decoding, cleaning, downsampling and the heading state."""

import math

import numpy as np
import pytest
from dacsac_policy.preprocess import (
    FovError,
    ImageError,
    decode_depth_image,
    depth_quality,
    depth_to_input,
    fov_crop,
    heading_state,
)


def test_decode_32fc1_with_row_padding_keeps_rep118_markers():
    img = np.array([[1.0, np.nan, 3.0], [np.inf, 0.0, 12.0]], dtype="<f4")
    padded = np.zeros((2, 4), dtype="<f4")
    padded[:, :3] = img
    out = decode_depth_image("32FC1", 2, 3, 16, padded.tobytes(), max_range_m=10.0)
    assert out.dtype == np.float32
    # valid values are clipped to the range; NaN (invalid), +inf (nothing in range), 0 (invalid) stay
    np.testing.assert_array_equal(out, [[1.0, np.nan, 3.0], [np.inf, 0.0, 10.0]])


def test_decode_16uc1_millimetres_and_big_endian():
    mm = np.array([[1500, 0], [250, 65535]], dtype=">u2")
    out = decode_depth_image("16UC1", 2, 2, 4, mm.tobytes(), is_bigendian=True, max_range_m=20.0)
    np.testing.assert_allclose(out, [[1.5, 0.0], [0.25, 20.0]], rtol=1e-6)


def test_invalid_pixels_are_never_free_space():
    d = np.full((8, 8), 6.0, dtype=np.float32)
    d[1, 2:5] = 0.0  # 16UC1-style holes between 6 m and a 2 m obstacle
    d[1, 5] = 2.0
    d[2, :] = np.nan  # a whole invalid row takes its column neighbours
    d[3, 0] = -np.inf  # too close: an obstacle at the lens
    d[0, 7] = np.inf  # nothing within range
    fill = depth_to_input(d, 8, 10.0)[0] * 10.0
    # holes take the nearer of the nearest valid pixels left (6 m) and right (2 m) in their row
    np.testing.assert_allclose(fill[1], [6, 6, 2, 2, 2, 2, 6, 6], rtol=1e-6)
    # a whole invalid row takes the nearer of the pixels above (row 1) and below (row 3: -inf = 0 m)
    np.testing.assert_allclose(fill[2], [0, 6, 2, 2, 2, 2, 6, 6], rtol=1e-6)
    assert fill[3, 0] == 0.0 and fill[0, 7] == 10.0
    near = depth_to_input(d, 8, 10.0, rule="near")[0] * 10.0
    assert near[1, 2] == 0.0 and near[2].max() == 0.0
    far = depth_to_input(d, 8, 10.0, rule="far")[0] * 10.0
    assert far[1, 2] == 10.0 and far[2].min() == 10.0
    with pytest.raises(ValueError, match="rule"):
        depth_to_input(d, 8, 10.0, rule="ignore")


def test_fill_downsamples_valid_pixels_only():
    d = np.full((64, 64), 4.0, dtype=np.float32)
    d[::2, ::2] = 0.0  # a quarter of the pixels dropped: every 2x2 block keeps three valid ones
    np.testing.assert_allclose(depth_to_input(d, 32, 10.0), 0.4, rtol=1e-6)
    odd = np.full((48, 80), 5.0, dtype=np.float32)
    odd[:, :40] = np.nan  # area interpolation branch
    x = depth_to_input(odd, 32, 10.0)[0]
    np.testing.assert_allclose(x, 0.5, rtol=1e-5)
    assert float(depth_to_input(np.full((64, 64), np.nan, np.float32), 32, 10.0).max()) == 0.0


def test_depth_quality_counts_invalid_and_in_range():
    d = np.array([[1.0, np.nan, 0.0, np.inf], [-np.inf, 25.0, 3.0, -1.0]], dtype=np.float32)
    q = depth_quality(d, 20.0)
    assert q.invalid == 4 / 8  # NaN, 0, -inf, -1
    assert q.in_range == 2 / 8  # 1 m and 3 m (25 m is beyond range, +inf is nothing in range)
    assert q.blind_reason(0.6) is None
    assert "50 %" in q.blind_reason(0.3)
    far = depth_quality(np.full((2, 2), np.inf, np.float32), 20.0)
    assert far.invalid == 0.0 and "within range" in far.blind_reason(0.5)


def test_fov_crop_to_the_trained_field_of_view():
    # 640 x 480 camera, 100 deg horizontal: fx = 320 / tan(50 deg); crop to 90 x 60 deg
    fx = 320 / math.tan(math.radians(50))
    crop = fov_crop(640, 480, fx, fx, 320.0, 240.0, 90.0, 60.0)
    assert round(crop.camera_hfov_deg, 6) == 100.0
    assert crop.cols == slice(round(320 - fx), round(320 + fx))
    reach = fx * math.tan(math.radians(30))
    assert crop.rows == slice(round(240 - reach), round(240 + reach))
    rows, cols = crop.rows.stop - crop.rows.start, crop.cols.stop - crop.cols.start
    assert crop.apply(np.zeros((480, 640))).shape == (rows, cols)
    with pytest.raises(FovError, match="vertical"):
        fov_crop(640, 480, fx, fx, 320.0, 240.0, 90.0, 90.0)  # vertical fov is 2 atan(240 / fx) = 83.6 deg
    assert fov_crop(640, 480, fx, fx, 320.0, 240.0, 90.0, 88.0, tolerance_deg=3.0).rows == slice(0, 480)
    # the simulator's own 32 x 32, 90 deg camera (optical centre at (16, 15)) is used whole
    sim = fov_crop(32, 32, 16.0, 16.0, 16.0, 15.0, 90.0, 90.0, tolerance_deg=2.0)
    assert (sim.rows, sim.cols) == (slice(0, 32), slice(0, 32))
    with pytest.raises(FovError, match="focal"):
        fov_crop(640, 480, 0.0, fx, 320.0, 240.0, 90.0, 60.0)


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
    with pytest.raises(ImageError):
        depth_to_input(np.zeros((2, 8, 8)), 32, 10.0)


def test_heading_state_convention():
    c, s = heading_state(0.0, 0.0, 0.0, 10.0, 0.0)
    assert (c, s) == pytest.approx((1.0, 0.0))
    c, s = heading_state(0.0, 0.0, 0.0, 0.0, 5.0)  # goal to the left
    assert (c, s) == pytest.approx((0.0, 1.0), abs=1e-12)
    c, s = heading_state(1.0, 1.0, math.pi / 2, 1.0, 0.0)  # facing +y, goal behind
    assert (c, s) == pytest.approx((-1.0, 0.0), abs=1e-12)
