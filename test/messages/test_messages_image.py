"""sensor_msgs/Image <-> numpy conversions."""

from __future__ import annotations

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from hypothesis import given, settings
from hypothesis import strategies as st
from sensor_msgs.msg import Image

from pa_bicoop_ros.messages.image import (
    SUPPORTED_ENCODINGS,
    ImageConversionError,
    image_to_depth_m,
    image_to_numpy,
    image_to_rgb,
    numpy_to_image,
)

# encoding -> (channels, dtype) as the tests expect them, written independently of the module.
ENCODINGS: dict[str, tuple[int, np.dtype]] = {
    "rgb8": (3, np.dtype(np.uint8)),
    "bgr8": (3, np.dtype(np.uint8)),
    "rgba8": (4, np.dtype(np.uint8)),
    "bgra8": (4, np.dtype(np.uint8)),
    "mono8": (1, np.dtype(np.uint8)),
    "mono16": (1, np.dtype(np.uint16)),
    "16UC1": (1, np.dtype(np.uint16)),
    "32FC1": (1, np.dtype(np.float32)),
}


def random_pixels(encoding: str, height: int, width: int, seed: int = 0) -> np.ndarray:
    channels, dtype = ENCODINGS[encoding]
    shape = (height, width) if channels == 1 else (height, width, channels)
    rng = np.random.default_rng(seed)
    if dtype == np.float32:
        pixels = rng.uniform(0.0, 5.0, shape).astype(np.float32)
        pixels.flat[:2] = [np.nan, np.inf]  # invalid depth readings must survive untouched
        return pixels
    return rng.integers(0, np.iinfo(dtype).max, shape, endpoint=True, dtype=dtype)


def pad_rows(msg: Image, padding: int, seed: int = 1) -> Image:
    """``msg`` with ``padding`` garbage bytes appended to every row."""
    rows = np.frombuffer(bytes(msg.data), np.uint8).reshape(msg.height, msg.step)
    garbage = np.random.default_rng(seed).integers(0, 256, (msg.height, padding), dtype=np.uint8)
    return Image(
        height=msg.height,
        width=msg.width,
        encoding=msg.encoding,
        is_bigendian=msg.is_bigendian,
        step=msg.step + padding,
        data=np.hstack([rows, garbage]).tobytes(),
    )


def test_the_tests_cover_every_supported_encoding() -> None:
    assert set(ENCODINGS) == set(SUPPORTED_ENCODINGS)


@pytest.mark.parametrize("encoding", ENCODINGS)
def test_round_trip_is_exact(encoding: str) -> None:
    pixels = random_pixels(encoding, 5, 7)
    msg = numpy_to_image(pixels, encoding)
    channels, dtype = ENCODINGS[encoding]
    assert (msg.height, msg.width, msg.encoding) == (5, 7, encoding)
    assert msg.step == 7 * channels * dtype.itemsize
    assert msg.is_bigendian == 0
    assert len(msg.data) == msg.step * msg.height
    decoded = image_to_numpy(msg)
    assert decoded.dtype == dtype and decoded.shape == pixels.shape
    np.testing.assert_array_equal(decoded, pixels)


@pytest.mark.parametrize("encoding", ENCODINGS)
def test_padded_rows_round_trip_ignoring_the_padding(encoding: str) -> None:
    pixels = random_pixels(encoding, 4, 6)
    padded = pad_rows(numpy_to_image(pixels, encoding), padding=8)
    np.testing.assert_array_equal(image_to_numpy(padded), pixels)


@settings(max_examples=60, deadline=None)
@given(
    encoding=st.sampled_from(sorted(ENCODINGS)),
    height=st.integers(1, 9),
    width=st.integers(1, 9),
    padding_elements=st.integers(0, 5),
    seed=st.integers(0, 2**16),
)
def test_any_size_and_padding_round_trips(
    encoding: str, height: int, width: int, padding_elements: int, seed: int
) -> None:
    pixels = random_pixels(encoding, height, width, seed)
    padding = padding_elements * pixels.dtype.itemsize
    padded = pad_rows(numpy_to_image(pixels, encoding), padding, seed)
    np.testing.assert_array_equal(image_to_numpy(padded), pixels)


def test_tight_and_padded_native_images_are_read_only_views_of_the_message() -> None:
    pixels = random_pixels("rgb8", 4, 5)
    for msg in (numpy_to_image(pixels, "rgb8"), pad_rows(numpy_to_image(pixels, "rgb8"), 3)):
        decoded = image_to_numpy(msg)
        assert np.shares_memory(decoded, np.frombuffer(msg.data, np.uint8))
        assert not decoded.flags.writeable


def test_odd_row_padding_is_fine_for_byte_channels() -> None:
    # e.g. width 5 rgb8 rows aligned to 4 bytes: step 16, not a multiple of the 3-byte pixel
    pixels = random_pixels("rgb8", 3, 5)
    padded = pad_rows(numpy_to_image(pixels, "rgb8"), padding=1)
    assert padded.step == 16
    np.testing.assert_array_equal(image_to_numpy(padded), pixels)


def test_big_endian_16uc1_is_read_in_native_order() -> None:
    depth_mm = np.array([[0, 1, 256], [1500, 4660, 65535]], dtype=">u2")
    msg = Image(
        height=2, width=3, encoding="16UC1", is_bigendian=1, step=6, data=depth_mm.tobytes()
    )
    decoded = image_to_numpy(msg)
    assert decoded.dtype == np.dtype(np.uint16) and decoded.dtype.isnative
    np.testing.assert_array_equal(decoded, [[0, 1, 256], [1500, 4660, 65535]])
    np.testing.assert_allclose(image_to_depth_m(msg), [[0, 0.001, 0.256], [1.5, 4.66, 65.535]])


def test_big_endian_padded_32fc1_is_read_in_native_order() -> None:
    depth_m = np.array([[0.5, 1.25], [np.nan, 3.0]], dtype=">f4")
    rows = np.hstack([depth_m.view(np.uint8).reshape(2, 8), np.full((2, 4), 0xAB, np.uint8)])
    msg = Image(height=2, width=2, encoding="32FC1", is_bigendian=1, step=12, data=rows.tobytes())
    np.testing.assert_array_equal(image_to_numpy(msg), [[0.5, 1.25], [np.nan, 3.0]])


def test_numpy_to_image_writes_little_endian_from_big_endian_arrays() -> None:
    depth_mm = np.array([[1500, 2]], dtype=">u2")
    msg = numpy_to_image(depth_mm, "16UC1")
    assert bytes(msg.data) == np.array([[1500, 2]], dtype="<u2").tobytes()


def test_numpy_to_image_accepts_non_contiguous_arrays_and_sets_the_header() -> None:
    pixels = random_pixels("rgba8", 6, 8)[::2, 1::3]
    msg = numpy_to_image(pixels, "rgba8", stamp=Time(sec=12, nanosec=34), frame_id="cam_left")
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (12, 34)
    assert msg.header.frame_id == "cam_left"
    np.testing.assert_array_equal(image_to_numpy(msg), pixels)


def test_every_colour_encoding_gives_the_same_rgb() -> None:
    rgb = random_pixels("rgb8", 4, 5)
    alpha = np.full((4, 5, 1), 7, np.uint8)
    messages = [
        numpy_to_image(rgb, "rgb8"),
        numpy_to_image(rgb[..., ::-1], "bgr8"),
        numpy_to_image(np.concatenate([rgb, alpha], axis=2), "rgba8"),
        numpy_to_image(np.concatenate([rgb[..., ::-1], alpha], axis=2), "bgra8"),
    ]
    for msg in messages:
        converted = image_to_rgb(msg)
        assert converted.dtype == np.uint8 and converted.flags.c_contiguous, msg.encoding
        np.testing.assert_array_equal(converted, rgb, err_msg=msg.encoding)


def test_tight_rgb8_to_rgb_is_the_zero_copy_view() -> None:
    msg = numpy_to_image(random_pixels("rgb8", 4, 5), "rgb8")
    assert np.shares_memory(image_to_rgb(msg), np.frombuffer(msg.data, np.uint8))


def test_grey_image_gives_the_same_rgb_in_every_colour_encoding_including_mono() -> None:
    grey = random_pixels("mono8", 3, 4)
    rgb = np.repeat(grey[..., np.newaxis], 3, axis=2)
    alpha = np.zeros((3, 4, 1), np.uint8)
    messages = [
        numpy_to_image(grey, "mono8"),
        numpy_to_image(rgb, "rgb8"),
        numpy_to_image(rgb, "bgr8"),
        numpy_to_image(np.concatenate([rgb, alpha], axis=2), "rgba8"),
        numpy_to_image(np.concatenate([rgb, alpha], axis=2), "bgra8"),
    ]
    for msg in messages:
        np.testing.assert_array_equal(image_to_rgb(msg), rgb, err_msg=msg.encoding)


@pytest.mark.parametrize("encoding", ["mono16", "16UC1", "32FC1"])
def test_image_to_rgb_rejects_depth_encodings(encoding: str) -> None:
    with pytest.raises(ImageConversionError, match=f"'{encoding}' is not a colour encoding"):
        image_to_rgb(numpy_to_image(random_pixels(encoding, 2, 2), encoding))


@pytest.mark.parametrize("encoding", ["16UC1", "mono16"])
def test_millimetre_depth_becomes_metres(encoding: str) -> None:
    msg = numpy_to_image(np.array([[0, 1500], [1, 65535]], np.uint16), encoding)
    depth = image_to_depth_m(msg)
    assert depth.dtype == np.float32
    assert depth[0, 0] == 0.0 and depth[0, 1] == 1.5
    np.testing.assert_allclose(depth, [[0.0, 1.5], [0.001, 65.535]], rtol=1e-7)


def test_metre_depth_is_returned_as_is() -> None:
    depth = random_pixels("32FC1", 3, 4)
    decoded = image_to_depth_m(numpy_to_image(depth, "32FC1"))
    assert decoded.dtype == np.float32
    np.testing.assert_array_equal(decoded, depth)


def test_image_to_depth_rejects_colour() -> None:
    with pytest.raises(ImageConversionError, match="'rgb8' is not a depth encoding"):
        image_to_depth_m(numpy_to_image(random_pixels("rgb8", 2, 2), "rgb8"))


def test_unknown_encoding_is_named() -> None:
    msg = Image(height=1, width=2, encoding="yuv422", step=4, data=bytes(4))
    with pytest.raises(ImageConversionError, match="unsupported image encoding 'yuv422'"):
        image_to_numpy(msg)
    with pytest.raises(ImageConversionError, match="'yuv422'"):
        numpy_to_image(np.zeros((1, 2, 2), np.uint8), "yuv422")


def test_truncated_data_names_the_sizes() -> None:
    msg = numpy_to_image(random_pixels("bgr8", 4, 5), "bgr8")
    msg.data = msg.data[:-1]
    with pytest.raises(ImageConversionError, match=r"bgr8 image data has 59 bytes, .* = 60"):
        image_to_numpy(msg)


def test_step_smaller_than_a_row_is_rejected() -> None:
    msg = Image(height=2, width=4, encoding="rgb8", step=11, data=bytes(22))
    with pytest.raises(ImageConversionError, match=r"step 11 is smaller .* 4 \* 3 = 12"):
        image_to_numpy(msg)


def test_step_splitting_a_multi_byte_channel_is_rejected() -> None:
    msg = Image(height=2, width=2, encoding="16UC1", step=5, data=bytes(10))
    with pytest.raises(ImageConversionError, match="step 5 is not a multiple of its 2-byte"):
        image_to_numpy(msg)


@pytest.mark.parametrize("width, height", [(0, 3), (3, 0), (0, 0)])
def test_zero_size_is_rejected(width: int, height: int) -> None:
    msg = Image(height=height, width=width, encoding="mono8", step=width, data=b"")
    with pytest.raises(ImageConversionError, match=f"zero size: width={width}, height={height}"):
        image_to_numpy(msg)


@pytest.mark.parametrize(
    "array, encoding, problem",
    [
        (np.zeros((2, 2), np.float64), "32FC1", "32FC1 needs dtype float32, got float64"),
        (np.zeros((2, 2), np.int16), "16UC1", "16UC1 needs dtype uint16, got int16"),
        (np.zeros((2, 2, 3), np.uint8), "mono8", r"mono8 needs .* \(H, W\), got \(2, 2, 3\)"),
        (np.zeros((2, 2, 4), np.uint8), "rgb8", r"rgb8 needs .* \(H, W, 3\), got \(2, 2, 4\)"),
        (np.zeros(4, np.uint8), "mono8", r"mono8 needs .* got \(4,\)"),
        (np.zeros((0, 3, 3), np.uint8), "bgr8", "bgr8 array has zero size: width=3, height=0"),
    ],
)
def test_numpy_to_image_rejects_wrong_dtype_shape_or_size(
    array: np.ndarray, encoding: str, problem: str
) -> None:
    with pytest.raises(ImageConversionError, match=problem):
        numpy_to_image(array, encoding)
