"""`pa-bicoop calibrate arm`: touches in teach mode -> tool offset and base pose -> the cell file -> the URDF."""

import dataclasses

import numpy as np
import pytest

from pa_bicoop_ros.cell import load_cell
from pa_bicoop_ros.cell.arm_geometry_update import CellFileEditError, update_arm_geometry
from pa_bicoop_ros.cli.calibrate_arm import read_points, touch_points, write_fit
from pa_bicoop_ros.cli.cell import summarise_cell
from pa_bicoop_ros.configuration import ConfigError
from pa_bicoop_ros.geometry.se3 import make_transform
from pa_bicoop_ros.hardware import DofbotArm, SimulatedServoBus
from pa_bicoop_ros.kinematics.cell_model import CellKinematics
from pa_bicoop_ros.kinematics.touch_calibration import Touch, fit_arm

NOMINAL_TOOL_OFFSET = 0.07385 + 0.0681  # urdf/dofbot.urdf: wrist pitch -> wrist roll -> gripping point


def with_left_arm(cell, **changes):
    arms = dict(cell.arms)
    arms["left"] = dataclasses.replace(arms["left"], **changes)
    return dataclasses.replace(cell, arms=arms)


def yaw(degrees):
    angle = np.radians(degrees)
    return np.array([[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]])


def touch_configurations(kinematics, count, seed=3):
    """Varied arm poses (base angle, reach, tilt) with the gripping point above the table."""
    rng = np.random.default_rng(seed)
    configurations = []
    while len(configurations) < count:
        q = np.concatenate([rng.uniform([-1.0, -0.2, 0.2, 0.2, -1.0], [1.0, 1.0, 1.3, 1.3, 1.0]), [0.0]])
        if kinematics.tool_pose("left", q)[2, 3] > 0.01:
            configurations.append(q)
    return configurations


def test_tool_offset_and_base_pose_are_recovered_from_touches(tmp_path):
    nominal = load_cell()
    # The real arm: its gripping point 5 cm further out than the URDF says, its base 1 cm off and
    # turned by half a degree.
    true_base = make_transform(yaw(0.5), nominal.arms["left"].base_pose[:3, 3] + [0.006, -0.007, 0.0044])
    real = CellKinematics(with_left_arm(nominal, tool_offset_m=NOMINAL_TOOL_OFFSET + 0.05, base_pose=true_base))
    configurations = touch_configurations(real, 8)
    points = {f"P{i}": real.tool_pose("left", q)[:3, 3] for i, q in enumerate(configurations)}

    # Teach mode on a simulated arm: each touch puts the servos where the hand holds them.
    bus = SimulatedServoBus(read_noise_counts=0.5, seed=1)
    arm = DofbotArm.from_arm_config(bus, nominal.arms["left"])
    hands = iter(configurations)

    def touch(prompt):
        assert "put the left gripping point on P" in prompt
        for servo_id, angle in zip(range(1, 7), arm.servo_map.to_servo_deg(next(hands))):
            bus.move_by_hand(servo_id, angle)

    touches = touch_points(arm, points, touch)
    assert bus.torque_on.all()  # the arm holds when it is done
    fit = fit_arm(CellKinematics(nominal), "left", touches)
    assert abs(fit.tool_offset_m - (NOMINAL_TOOL_OFFSET + 0.05)) < 0.002
    assert np.linalg.norm(fit.base_pose[:3, 3] - true_base[:3, 3]) < 0.002
    assert np.max(fit.residuals_m) < 0.002

    # Into a copy of the cell file, comments kept, the other arm untouched; its model hits the points.
    cell_file = tmp_path / "cell.yaml"
    cell_file.write_text(nominal.source.read_text())
    write_fit(cell_file, cell_file, "left", fit)
    text = cell_file.read_text()
    assert "# The default two-DoFbot cell" in text and "fitted by pa-bicoop calibrate arm" in text
    fitted = load_cell(cell_file)
    assert fitted.arms["left"].tool_offset_m == pytest.approx(fit.tool_offset_m, abs=1e-6)
    np.testing.assert_allclose(fitted.arms["left"].base_pose, fit.base_pose, atol=1e-5)
    np.testing.assert_array_equal(fitted.arms["right"].base_pose, nominal.arms["right"].base_pose)
    model = CellKinematics(fitted)
    assert f"geometry   tool offset {fit.tool_offset_m:.4f} m" in "\n".join(summarise_cell(fitted, model))
    for q, point in zip(configurations, points.values()):
        assert np.linalg.norm(model.tool_pose("left", q)[:3, 3] - point) < 0.002
    # A second calibration replaces the values instead of adding a block.
    write_fit(cell_file, cell_file, "left", dataclasses.replace(fit, tool_offset_m=0.15))
    assert cell_file.read_text().count("tool_offset_m") == 1 and load_cell(cell_file).arms["left"].tool_offset_m == 0.15


def test_touches_that_do_not_separate_tool_and_base_are_refused():
    cell = load_cell()
    # The arm axis points the same way at every touch: the tool offset trades against the base.
    same_tilt = [np.array([0.0, a, 1.0 - a, 0.6, 0.0, 0.0]) for a in (-0.1, 0.2, 0.4, 0.6)]
    kinematics = CellKinematics(cell)
    touches = [Touch(kinematics.tool_pose("left", q)[:3, 3], q) for q in same_tilt]
    with pytest.raises(ValueError, match="touch with the gripper tilted differently"):
        fit_arm(kinematics, "left", touches)
    with pytest.raises(ValueError, match="at least 3 touches"):
        fit_arm(kinematics, "left", touches[:2])


def test_the_urdf_takes_shoulder_height_and_tool_offset_from_the_cell():
    cell = load_cell()
    home = CellKinematics(cell).tool_pose("left", np.zeros(6))[2, 3]
    measured = CellKinematics(with_left_arm(cell, shoulder_height_m=0.1255, tool_offset_m=0.194))
    # Straight up, the gripping point rises by both differences; the right arm stays.
    rise = (0.1255 - (0.06605 + 0.04145)) + (0.194 - NOMINAL_TOOL_OFFSET)
    assert measured.tool_pose("left", np.zeros(6))[2, 3] == pytest.approx(home + rise, abs=1e-9)
    assert measured.tool_pose("right", np.zeros(6))[2, 3] == pytest.approx(home, abs=1e-9)
    with pytest.raises(ConfigError, match="tool_offset_m.*not beyond the URDF's fixed part"):
        CellKinematics(with_left_arm(cell, tool_offset_m=0.05))


def test_a_cell_file_not_in_block_style_is_refused():
    inline = "arms:\n  left:\n    base_pose: {xyz: [0, 0, 0], quat_xyzw: [0, 0, 0, 1]}\n"
    with pytest.raises(CellFileEditError, match="'base_pose:' is written inline"):
        update_arm_geometry(inline, "left", np.eye(4), 0.15)
    with pytest.raises(CellFileEditError, match="no 'right:' entry"):
        update_arm_geometry(inline, "right", np.eye(4), 0.15)


def test_the_points_file_is_read_and_a_bad_one_named_by_key(tmp_path):
    path = tmp_path / "points.yaml"
    path.write_text("points:\n  corner: [0.2, 0.1, 0.0]\n  centre: [0.25, 0, 0.01]\n")
    points = read_points(path)
    assert list(points) == ["corner", "centre"]
    np.testing.assert_allclose(points["centre"], [0.25, 0.0, 0.01])
    for text, key, message in [
        ("points:\n  corner: [0.2, 0.1]\n", "points.corner", "expected a list of 3 numbers, got a list of 2"),
        ("points:\n  corner: [0.2, x, 0]\n", "points.corner.1", "expected a finite number, got str 'x'"),
        ("points: {}\nunits: mm\n", "", "unknown key(s): units"),
    ]:
        path.write_text(text)
        with pytest.raises(ConfigError) as caught:
            read_points(path)
        assert (caught.value.source, caught.value.key) == (str(path), key)
        assert message in str(caught.value)
