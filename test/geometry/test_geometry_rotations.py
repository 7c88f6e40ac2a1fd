"""Rotations: the RVT Euler convention, quaternions, gimbal lock, angle arithmetic and bins."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from pa_bicoop_ros.geometry.rotations import (
    angle_difference_deg,
    bins_to_euler,
    circular_distance_deg,
    euler_to_bins,
    euler_to_matrix,
    euler_to_quaternion,
    matrix_to_euler,
    matrix_to_quaternion,
    quaternion_to_euler,
    quaternion_to_matrix,
    wrap_degrees,
)

PROPERTY = settings(max_examples=200, deadline=None)

seeds = st.integers(0, 2**32 - 1)


def random_unit_vector(seed, size):
    """A normalised Gaussian vector: uniform on the unit sphere."""
    vector = np.random.default_rng(seed).normal(size=size)
    return vector / np.linalg.norm(vector)


# Uniform on the 3-sphere, i.e. uniformly random rotations.
unit_quaternions = seeds.map(lambda seed: random_unit_vector(seed, 4))
# Within a hair of a half turn (w tiny), where the trace-only conversion loses accuracy.
near_half_turn_quaternions = st.builds(
    lambda seed, w: np.append(np.sqrt(1.0 - w * w) * random_unit_vector(seed, 3), w),
    seeds,
    st.floats(0.0, 1e-6),
)
random_matrices = unit_quaternions.map(quaternion_to_matrix)
angles_deg = st.floats(-720.0, 720.0)
random_eulers_deg = st.tuples(angles_deg, angles_deg, angles_deg).map(np.array)
# b exactly at +-90 or within 1e-7..1e-3 degrees of it on either side.
gimbal_offsets_deg = st.one_of(st.just(0.0), st.floats(1e-7, 1e-3), st.floats(-1e-3, -1e-7))
near_gimbal_eulers = st.builds(
    lambda a, sign, offset, c: np.array([a, sign * (90.0 - offset), c]),
    angles_deg,
    st.sampled_from([1.0, -1.0]),
    gimbal_offsets_deg,
    angles_deg,
)


def rotation_x(deg):
    c, s = np.cos(np.deg2rad(deg)), np.sin(np.deg2rad(deg))
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def rotation_z(deg):
    c, s = np.cos(np.deg2rad(deg)), np.sin(np.deg2rad(deg))
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def assert_proper_rotation(matrix):
    assert_allclose(matrix @ matrix.swapaxes(-1, -2), np.eye(3), atol=1e-12)
    assert_allclose(np.linalg.det(matrix), 1.0, atol=1e-12)


def assert_same_quaternion_up_to_sign(actual, expected):
    error = min(np.abs(actual - expected).max(), np.abs(actual + expected).max())
    assert error < 1e-12, (actual, expected)


# --- hand-checked convention -------------------------------------------------------------


def test_first_angle_rotates_about_x():
    expected = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    assert_allclose(euler_to_matrix([90.0, 0.0, 0.0]), expected, atol=1e-15)


def test_third_angle_rotates_about_z():
    expected = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    assert_allclose(euler_to_matrix([0.0, 0.0, 90.0]), expected, atol=1e-15)


def test_extrinsic_order_applies_x_first_then_z():
    # Rz(90) @ Rx(90) multiplied out by hand; intrinsic order would give Rx(90) @ Rz(90).
    expected = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    assert_allclose(euler_to_matrix([90.0, 0.0, 90.0]), expected, atol=1e-15)
    assert_allclose(expected, rotation_z(90) @ rotation_x(90), atol=1e-15)


def test_quaternion_of_quarter_turn_about_z():
    half = np.sqrt(0.5)
    assert_allclose(euler_to_quaternion([0.0, 0.0, 90.0]), [0.0, 0.0, half, half], atol=1e-15)
    assert_allclose(quaternion_to_euler([0.0, 0.0, half, half]), [0.0, 0.0, 90.0], atol=1e-12)


def test_integer_input_becomes_float64():
    assert euler_to_matrix(np.array([90, 0, 0])).dtype == np.float64


# --- round trips and gimbal lock -------------------------------------------------------------


@PROPERTY
@given(unit_quaternions)
def test_matrix_survives_euler_round_trip(quaternion):
    matrix = quaternion_to_matrix(quaternion)
    euler = matrix_to_euler(matrix)
    assert np.all((euler >= 0) & (euler < 360))
    assert_allclose(euler_to_matrix(euler), matrix, atol=1e-9)


@PROPERTY
@given(near_gimbal_eulers)
def test_matrix_survives_euler_round_trip_near_gimbal_lock(euler):
    matrix = euler_to_matrix(euler)
    assert_allclose(euler_to_matrix(matrix_to_euler(matrix)), matrix, atol=1e-9)


@pytest.mark.parametrize(
    ("euler", "expected"),
    [
        ([30.0, 90.0, 70.0], [320.0, 90.0, 0.0]),  # at b = 90 only a - c is defined
        ([30.0, -90.0, 70.0], [100.0, 270.0, 0.0]),  # at b = -90 only a + c is defined
        ([0.0, 90.0, 0.0], [0.0, 90.0, 0.0]),
    ],
)
def test_gimbal_lock_folds_third_angle_into_first(euler, expected):
    assert_allclose(matrix_to_euler(euler_to_matrix(euler)), expected, atol=1e-9)


@PROPERTY
@given(st.one_of(unit_quaternions, near_half_turn_quaternions))
def test_quaternion_survives_matrix_round_trip(quaternion):
    recovered = matrix_to_quaternion(quaternion_to_matrix(quaternion))
    assert recovered[3] >= 0
    assert_allclose(np.linalg.norm(recovered), 1.0, atol=1e-12)
    assert_same_quaternion_up_to_sign(recovered, quaternion)
    if quaternion[3] > 1e-6:  # away from w = 0 the canonical sign is unique
        assert_allclose(recovered, quaternion, atol=1e-12)


@PROPERTY
@given(st.one_of(random_matrices, near_gimbal_eulers.map(euler_to_matrix)))
def test_matrix_survives_quaternion_round_trip(matrix):
    assert_allclose(quaternion_to_matrix(matrix_to_quaternion(matrix)), matrix, atol=1e-12)


@pytest.mark.parametrize(
    ("matrix", "expected_quaternion"),
    [
        (np.diag([1.0, -1.0, -1.0]), [1.0, 0.0, 0.0, 0.0]),
        (np.diag([-1.0, 1.0, -1.0]), [0.0, 1.0, 0.0, 0.0]),
        (np.diag([-1.0, -1.0, 1.0]), [0.0, 0.0, 1.0, 0.0]),
        # Half turn about (1, 1, 0) / sqrt(2): R = 2 n n^T - I.
        (
            np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]]),
            [np.sqrt(0.5), np.sqrt(0.5), 0.0, 0.0],
        ),
    ],
)
def test_exact_half_turns_convert_to_quaternions(matrix, expected_quaternion):
    # The trace-only formula divides 0 by 0 here; Shepperd's branch must not.
    assert_same_quaternion_up_to_sign(matrix_to_quaternion(matrix), np.array(expected_quaternion))


@PROPERTY
@given(st.one_of(random_matrices, random_eulers_deg.map(euler_to_matrix)))
def test_rotation_matrices_are_orthonormal_with_unit_determinant(matrix):
    assert_proper_rotation(matrix)


@PROPERTY
@given(unit_quaternions, st.floats(1e-3, 1e3))
def test_quaternion_scale_does_not_change_rotation(quaternion, scale):
    expected = quaternion_to_matrix(quaternion)
    assert_allclose(quaternion_to_matrix(scale * quaternion), expected, atol=1e-12)


def test_zero_quaternion_is_rejected():
    with pytest.raises(ValueError, match="zero-norm"):
        quaternion_to_matrix(np.array([[0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0, 0.0]]))


def test_wrong_trailing_shape_is_rejected():
    with pytest.raises(ValueError, match=r"\(\.\.\., 3\)"):
        euler_to_matrix(np.zeros((2, 4)))


# --- angle arithmetic -------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("angle", "expected"), [(-10.0, 350.0), (360.0, 0.0), (725.0, 5.0), (-1e-20, 0.0)]
)
def test_wrap_degrees_is_half_open(angle, expected):
    assert wrap_degrees(angle) == pytest.approx(expected)
    assert wrap_degrees(angle) < 360.0


@pytest.mark.parametrize(
    ("a", "b", "signed", "unsigned"),
    [
        (45.0, 270.0, 135.0, 135.0),
        (350.0, 10.0, -20.0, 20.0),
        (10.0, 350.0, 20.0, 20.0),
        (180.0, 0.0, -180.0, 180.0),
    ],
)
def test_angle_differences(a, b, signed, unsigned):
    assert angle_difference_deg(a, b) == pytest.approx(signed)
    assert circular_distance_deg(a, b) == pytest.approx(unsigned)


@PROPERTY
@given(angles_deg, angles_deg)
def test_signed_difference_is_shortest_and_consistent(a, b):
    difference = angle_difference_deg(a, b)
    assert -180.0 <= difference < 180.0
    assert circular_distance_deg(wrap_degrees(b + difference), a) < 1e-9
    d = (a - b) % 360.0
    assert circular_distance_deg(a, b) == pytest.approx(min(d, 360.0 - d), abs=1e-9)


# --- bins -----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("angle", "expected_bin"),
    [(0.0, 0), (2.4, 0), (2.6, 1), (357.6, 0), (359.9, 0), (180.0, 36), (-5.0, 71), (362.6, 1)],
)
def test_euler_to_bins_rounds_to_nearest_and_wraps(angle, expected_bin):
    assert euler_to_bins(np.array([angle])).tolist() == [expected_bin]


def test_bins_are_int64_in_range():
    bins = euler_to_bins(np.linspace(-720.0, 720.0, 9999).reshape(-1, 3, 3), resolution=2.5)
    assert bins.dtype == np.int64
    assert bins.shape == (1111, 3, 3)
    assert bins.min() == 0 and bins.max() == 143


@PROPERTY
@given(angles_deg, st.sampled_from([1.0, 2.5, 5.0, 10.0, 45.0]))
def test_bin_centre_is_within_half_a_bin(angle, resolution):
    centre = bins_to_euler(euler_to_bins(angle, resolution), resolution)
    assert circular_distance_deg(centre, angle) <= resolution / 2 + 1e-9


@pytest.mark.parametrize("resolution", [7.0, 0.0, -5.0, float("nan"), float("inf")])
def test_bad_bin_resolution_is_rejected(resolution):
    with pytest.raises(ValueError, match="resolution"):
        euler_to_bins(np.zeros(3), resolution)
    with pytest.raises(ValueError, match="resolution"):
        bins_to_euler(np.zeros(3, dtype=np.int64), resolution)


# --- torch ------------------------------------------------------------------------------


def quaternion_batch(count, seed):
    return np.random.default_rng(seed).normal(size=(count, 4))


def euler_batch(count, seed):
    eulers = np.random.default_rng(seed).uniform(-400.0, 400.0, size=(count, 3))
    eulers[: count // 4, 1] = 90.0  # include gimbal lock
    return eulers


TORCH_CASES = {
    "euler_to_matrix": (euler_to_matrix, euler_batch(64, 1)),
    "matrix_to_euler": (matrix_to_euler, euler_to_matrix(euler_batch(64, 2))),
    "quaternion_to_matrix": (quaternion_to_matrix, quaternion_batch(64, 3)),
    "matrix_to_quaternion": (
        matrix_to_quaternion,
        quaternion_to_matrix(quaternion_batch(64, 4)),
    ),
    "euler_to_quaternion": (euler_to_quaternion, euler_batch(64, 5)),
    "quaternion_to_euler": (quaternion_to_euler, quaternion_batch(64, 6)),
    "wrap_degrees": (wrap_degrees, euler_batch(64, 7)),
    "euler_to_bins": (euler_to_bins, euler_batch(64, 8)),
}


@pytest.mark.parametrize("name", TORCH_CASES)
def test_torch_matches_numpy(name):
    torch = pytest.importorskip("torch")
    function, batch = TORCH_CASES[name]
    expected = function(batch)
    actual = function(torch.from_numpy(batch))
    assert isinstance(actual, torch.Tensor)
    assert actual.dtype == torch.from_numpy(expected).dtype
    if name.endswith("_euler") or name == "wrap_degrees":
        # Angles just either side of 0/360 are equal on the circle.
        assert circular_distance_deg(actual, torch.from_numpy(expected)).max() < 1e-9
    else:
        assert_allclose(actual.numpy(), expected, atol=1e-12)


@pytest.mark.parametrize("name", TORCH_CASES)
def test_torch_float32_stays_float32(name):
    torch = pytest.importorskip("torch")
    function, batch = TORCH_CASES[name]
    result = function(torch.from_numpy(batch).float())
    assert result.dtype == (torch.int64 if name == "euler_to_bins" else torch.float32)


def test_numpy_float32_stays_float32():
    assert euler_to_matrix(np.zeros(3, dtype=np.float32)).dtype == np.float32
    assert matrix_to_euler(np.eye(3, dtype=np.float32)).dtype == np.float32


def test_gradients_flow_through_euler_to_matrix():
    torch = pytest.importorskip("torch")
    euler = torch.tensor([[10.0, 20.0, 30.0], [200.0, -45.0, 5.0]], dtype=torch.float64)
    euler.requires_grad_()
    euler_to_matrix(euler)[..., 0, 1].sum().backward()
    assert torch.isfinite(euler.grad).all() and euler.grad.abs().sum() > 0


def test_gradients_flow_through_quaternion_round_trip():
    torch = pytest.importorskip("torch")
    quaternion = torch.tensor([0.1, -0.4, 0.3, 0.8], requires_grad=True)
    matrix_to_quaternion(quaternion_to_matrix(quaternion))[0].backward()
    assert torch.isfinite(quaternion.grad).all() and quaternion.grad.abs().sum() > 0


def test_torch_zero_quaternion_gives_identity_not_nan():
    torch = pytest.importorskip("torch")
    assert torch.equal(quaternion_to_matrix(torch.zeros(4)), torch.eye(3))
