"""Keyframe discovery (PerAct2's bimanual rule) on constructed two-arm joint trajectories."""

import numpy as np
import pytest

from pa_bicoop_ros.data.keyframe_discovery import (
    Keyframe,
    KeyframeSettings,
    discover_keyframes,
    gripper_closed_states,
    observation_frames,
)
from pa_bicoop_ros.data.synthetic_episode import segment_trajectory

RATE_HZ = 10.0
LEFT_J1, LEFT_J2, LEFT_GRIP, RIGHT_J1, RIGHT_J2, RIGHT_GRIP = 0, 1, 5, 6, 7, 11


def with_values(q, values):
    """A copy of cell joint vector q with {column: value} set."""
    q = np.array(q, dtype=float)
    q[list(values)] = list(values.values())
    return q


def constructed_demo():
    """Frames at 10 Hz; the comments give each segment's frames and why the expected keyframes fall there."""
    q0 = np.zeros(12)
    both = with_values(q0, {LEFT_J1: 0.5, RIGHT_J1: -0.5})  # 1..10: both arms move
    right_paused = with_values(both, {LEFT_J1: 1.0})  # 11..20: left moves on, right pauses: NOT a keyframe
    # 21..26 both still: central differences are 0 from frame 21 -> "stopped" at 21
    grasp = with_values(right_paused, {LEFT_GRIP: 1.2})  # 27..36: grip 0.12 per frame, >= 0.4 at frame 30
    reach = with_values(grasp, {RIGHT_J2: 0.5})  # 37..46: right arm moves; still from 47 -> "stopped" at 47
    # 47..52 still, with a one-frame jitter at 49 (speed 0.1 at 48 and 50): part of the pause
    release = with_values(reach, {LEFT_GRIP: 0.0})  # 53..62: grip 1.2 - 0.12 k, <= 0.25 first at frame 60
    leave = with_values(release, {LEFT_J2: 0.3, RIGHT_J1: 0.0})  # 63..68: both move until the last frame
    positions = segment_trajectory(
        q0,
        [(both, 10), (right_paused, 10), (right_paused, 6), (grasp, 10), (reach, 10), (reach, 6), (release, 10),
         (leave, 6)],
    )
    positions[49, RIGHT_J2] += 0.02
    return np.arange(len(positions)) / RATE_HZ, positions


def test_constructed_demo_has_exactly_the_expected_keyframes():
    times, positions = constructed_demo()
    assert len(positions) == 69
    keyframes = discover_keyframes(times, positions)
    assert [(k.frame, k.reasons) for k in keyframes] == [
        (21, ("stopped",)),
        (30, ("gripper",)),
        (47, ("stopped",)),
        (60, ("gripper",)),
        (68, ("last",)),
    ]


def test_after_a_gripper_keyframe_the_observation_waits_for_the_grip_to_finish():
    times, positions = constructed_demo()
    keyframes = discover_keyframes(times, positions)
    observed = observation_frames(keyframes, times, positions)
    # 0 before the first; the stop at 21 as it is; after the grasp at 30 (grip 0.48 rad, still
    # closing) frame 37, its first with the grip at 1.2 and still; the stop at 47; after the
    # release at 60 frame 63, the grip at 0 and still.
    assert observed.tolist() == [0, 21, 37, 47, 63]
    assert positions[37, LEFT_GRIP] == pytest.approx(1.2) and positions[30, LEFT_GRIP] < 1.2
    # A grip still moving until the next keyframe: the frame just before it (never the action's own).
    short = [keyframes[1], Keyframe(33, ("stopped",))]
    assert observation_frames(short, times, positions).tolist() == [0, 32]


def test_a_pause_of_one_arm_alone_is_not_a_keyframe():
    times, positions = constructed_demo()
    # Frames 11..20: the right arm is still (its speed is 0 from frame 12) while the left moves.
    right_speed = np.abs(np.gradient(positions[:, 6:], times, axis=0)).max(axis=1)
    assert np.all(right_speed[12:20] < 1e-9)
    assert not any(11 <= k.frame <= 20 for k in discover_keyframes(times, positions))


def test_the_stop_buffer_and_recorded_velocities():
    # Recorded velocities win over the positions (which here never change).
    times, positions = np.arange(30) / RATE_HZ, np.zeros((30, 12))
    velocities = np.zeros((30, 12))
    velocities[1:9, LEFT_J1] = 0.3  # 8 frames of motion: the stop at 9 is a keyframe
    velocities[12:15, RIGHT_J1] = 0.3  # 3 frames: shorter than the buffer of 4, part of the pause
    velocities[18:22, RIGHT_J2] = -0.3  # 4 frames: a new motion, stop keyframe at 22
    velocities[24:27, LEFT_GRIP] = 2.0  # gripper motion alone never makes a stop keyframe
    keyframes = discover_keyframes(times, positions, velocities=velocities)
    assert [(k.frame, k.reasons) for k in keyframes] == [(9, ("stopped",)), (22, ("stopped",)), (29, ("last",))]
    longer_buffer = discover_keyframes(times, positions, KeyframeSettings(stop_buffer_s=0.45), velocities)
    assert [k.frame for k in longer_buffer] == [9, 29]
    assert [k.frame for k in discover_keyframes(times, positions)] == [29]  # no velocities: nothing moves


def test_a_stop_just_before_the_end_is_left_to_the_last_frame():
    times, positions = np.arange(12) / RATE_HZ, np.zeros((12, 12))
    velocities = np.zeros((12, 12))
    velocities[1:10, LEFT_J1] = 0.3  # still from frame 10 = last - 1
    assert [(k.frame, k.reasons) for k in discover_keyframes(times, positions, velocities=velocities)] == [(11,
                                                                                                            ("last",))]


def test_gripper_states_follow_the_hysteresis():
    grip = np.array([0.0, 0.3, 0.45, 0.3, 0.26, 0.25, 0.3, 0.39, 0.4, 1.2])
    closed = gripper_closed_states(np.stack([grip, grip[::-1]], 1), KeyframeSettings())
    assert closed[:, 0].tolist() == [False, False, True, True, True, False, False, False, True, True]
    # Reversed (1.2, 0.4, 0.39, 0.3, 0.25, 0.26, 0.3, 0.45, 0.3, 0.0): starts closed, opens at 0.25.
    assert closed[:, 1].tolist() == [True, True, True, True, False, False, False, True, True, False]


def test_gripper_change_and_stop_on_one_frame_give_one_keyframe():
    times, positions = np.arange(20) / RATE_HZ, np.zeros((20, 12))
    positions[10:, RIGHT_GRIP] = 1.0  # right gripper reads closed from frame 10
    velocities = np.zeros((20, 12))
    velocities[1:10, LEFT_J2] = 0.2  # arms still from frame 10
    keyframes = discover_keyframes(times, positions, velocities=velocities)
    assert [(k.frame, k.reasons) for k in keyframes] == [(10, ("gripper",)), (19, ("last",))]


@pytest.mark.parametrize(
    "settings, message",
    [
        (dict(gripper_open_rad=0.5, gripper_close_rad=0.4), "gripper_open_rad"),
        (dict(stop_speed_rad_s=0.0), "stop_speed_rad_s"),
        (dict(stop_buffer_s=0.0), "stop_buffer_s"),
    ],
)
def test_bad_settings_are_refused(settings, message):
    with pytest.raises(ValueError, match=message):
        KeyframeSettings(**settings)


def test_bad_trajectories_are_refused():
    with pytest.raises(ValueError, match="positions"):
        discover_keyframes(np.arange(5.0), np.zeros((5, 6)))
    with pytest.raises(ValueError, match="strictly increase"):
        discover_keyframes(np.array([0.0, 0.1, 0.1]), np.zeros((3, 12)))


@pytest.mark.parametrize("rate_hz", [5.0, 10.0, 30.0])
def test_the_stop_buffer_is_a_duration_whatever_the_frame_rate(rate_hz):
    # A 0.6 s reach, a pause, a 0.2 s twitch (shorter than the buffer), still to the end: one stop
    # keyframe, when the reach ends, at every rate (4 frames missed the reach at 5 Hz and took the
    # twitch for a motion at 30 Hz).
    times = np.arange(int(4.0 * rate_hz)) / rate_hz
    velocities = np.zeros((len(times), 12))
    velocities[(times > 0) & (times <= 0.6), LEFT_J1] = 0.3
    velocities[(times > 2.0) & (times <= 2.2), RIGHT_J1] = 0.3
    keyframes = discover_keyframes(times, np.zeros((len(times), 12)), velocities=velocities)
    assert [k.reasons for k in keyframes] == [("stopped",), ("last",)]
    assert times[keyframes[0].frame] == pytest.approx(0.6 + 1.0 / rate_hz)
