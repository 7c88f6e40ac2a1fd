"""The expert's recovery detours: what a detour may change, that the expert still succeeds through
them, and the spans a live episode keeps for the dataset."""

import numpy as np
import pytest

import pa_bicoop_ros.sim  # noqa: F401  (sets the MUJOCO_GL default before mujoco is imported)
from pa_bicoop_ros.cell import ARM_SIDES
from pa_bicoop_ros.geometry.rotations import geodesic_deg
from pa_bicoop_ros.sim.baselines import Noise
from pa_bicoop_ros.sim.controller import KeyframeController
from pa_bicoop_ros.sim.episode import run_episode
from pa_bicoop_ros.sim.experts import make_expert
from pa_bicoop_ros.sim.live_episode import LiveEpisode, TrajectoryReport
from pa_bicoop_ros.sim.recovery_detours import DetourSettings, RecoveryDetours
from pa_bicoop_ros.sim.simulation import CellSimulation, compile_cell_model
from pa_bicoop_ros.sim.task_registry import make_task

ALWAYS = DetourSettings(share=1.0, noise=Noise(position_cm=2.0, rotation_deg=5.0))


@pytest.fixture(scope="module")
def handover(cell):
    task = make_task("handover_item")
    return task, CellSimulation(cell, compile_cell_model(cell, task), task.graspables)


class Logged:
    """RecoveryDetours, each keyframe it returns logged with whether it is a detour."""

    def __init__(self, detours):
        self.detours, self.log = detours, []

    def next_keyframe(self, sim):
        keyframe = self.detours.next_keyframe(sim)
        self.log.append((keyframe, self.detours.on_detour))
        return keyframe

    def on_refused(self, keyframe, reason):
        self.detours.on_refused(keyframe, reason)


def _episode(task, sim, cell, kinematics, seed, settings, made):
    def policy(s, _):
        made.append(Logged(RecoveryDetours(make_expert(task, s, kinematics), kinematics, settings,
                                           np.random.default_rng(seed))))
        return made[-1]
    return run_episode(task, sim, KeyframeController(cell, kinematics), seed, policy)


def test_detours_come_before_the_experts_keyframes_and_the_expert_still_succeeds(handover, cell, kinematics):
    task, sim = handover
    clean = run_episode(task, sim, KeyframeController(cell, kinematics), 4,
                        lambda s, _: make_expert(task, s, kinematics))
    made = []
    detoured = _episode(task, sim, cell, kinematics, 4, ALWAYS, made)
    assert clean.success and detoured.success, detoured.failure
    (logged,) = made
    assert detoured.refusals == []
    assert [keyframe for keyframe, _ in logged.log if keyframe is not None] == detoured.keyframes
    detours = 0
    for (before, _), (detour, on_detour), (after, _) in zip(logged.log, logged.log[1:], logged.log[2:]):
        if not on_detour:
            continue
        detours += 1
        for side in ARM_SIDES:
            arm, goal, previous = detour.arm(side), after.arm(side), before.arm(side)
            assert arm.gripper_closed == previous.gripper_closed  # a detour never grasps or releases
            assert arm.position[2] >= goal.position[2] - 1e-9  # never below the keyframe it goes before
            assert np.linalg.norm(arm.position - goal.position) < 0.08
            assert geodesic_deg(arm.quaternion_xyzw, goal.quaternion_xyzw) < 25.0
    assert detours >= 2
    assert len(detoured.keyframes) == len(clean.keyframes) + detours  # the expert's keyframes all came


def test_without_a_share_the_expert_is_unchanged(handover, cell, kinematics):
    task, sim = handover
    clean = run_episode(task, sim, KeyframeController(cell, kinematics), 5,
                        lambda s, _: make_expert(task, s, kinematics))
    detoured = _episode(task, sim, cell, kinematics, 5, DetourSettings(share=0.0), [])
    assert len(detoured.keyframes) == len(clean.keyframes)
    for a, b in zip(clean.keyframes, detoured.keyframes):
        for side in ARM_SIDES:
            np.testing.assert_allclose(a.arm(side).position, b.arm(side).position)


def test_a_refused_detour_is_followed_by_the_keyframe_it_went_before(handover, cell, kinematics):
    task, sim = handover
    episode = LiveEpisode(task, sim, kinematics, seed=3, expert=True, start_delay_s=0.0, detours=ALWAYS)
    report, sent = TrajectoryReport("idle", "", 0), []
    refused_one = False
    for stamp in range(10, 200):
        keyframe = episode.step(report, sim.joint_positions(), stamp_ns=stamp)
        if episode.done:
            break
        if keyframe is None:
            continue
        on_detour = episode.expert.on_detour
        sent.append((stamp, on_detour))
        refuse = on_detour and not refused_one
        refused_one |= refuse
        report = TrajectoryReport("refused" if refuse else "arrived", "too close" if refuse else "", stamp)
    assert refused_one and not episode.reason.startswith("keyframe"), episode.reason
    # Each detour's span runs from its stamp to the next keyframe's, the one it went before.
    stamps = [stamp for stamp, _ in sent]
    expected = [(stamp, stamps[i + 1]) for i, (stamp, on_detour) in enumerate(sent[:-1]) if on_detour]
    assert expected and episode.detours_ns[:len(expected)] == expected


def test_a_share_outside_zero_to_one_is_refused():
    with pytest.raises(ValueError, match="detour share"):
        DetourSettings(share=1.5)
