"""A refusal does not end an episode: the arms hold and the policy is asked again; three in a row do."""

from dataclasses import replace

import numpy as np
import pytest

import pa_bicoop_ros.sim  # noqa: F401  (sets the MUJOCO_GL default before mujoco is imported)

from pa_bicoop_ros.sim.controller import KeyframeController
from pa_bicoop_ros.sim.episode import MAX_REFUSALS_IN_A_ROW, run_episode
from pa_bicoop_ros.sim.experts import make_expert
from pa_bicoop_ros.sim.simulation import CellSimulation, compile_cell_model
from pa_bicoop_ros.sim.task_registry import make_task


@pytest.fixture(scope="module")
def scene(cell):
    task = make_task("lift_tray")
    return task, CellSimulation(cell, compile_cell_model(cell, task), task.graspables)


def out_of_reach(keyframe):
    """The keyframe with the left tool half a metre up: far beyond any projection."""
    return replace(keyframe, left=replace(keyframe.left, position=keyframe.left.position + [0.0, 0.0, 0.5]))


class RefusedFirst:
    """The expert, whose first `refusals` answers are out of reach; then its keyframes as they are."""

    def __init__(self, expert, refusals):
        self.expert, self.refusals, self.told = expert, refusals, []
        self.pending = None

    def next_keyframe(self, sim):
        keyframe = self.pending or self.expert.next_keyframe(sim)
        self.pending = None
        if len(self.told) < self.refusals:
            self.pending = keyframe  # asked again: the same step, now as it should be
            return out_of_reach(keyframe)
        return keyframe

    def on_refused(self, keyframe, reason):
        self.told.append(reason)


def run(scene, cell, kinematics, refusals):
    task, sim = scene
    policies = []

    def make_policy(s, _):
        policies.append(RefusedFirst(make_expert(task, s, kinematics), refusals))
        return policies[-1]

    return run_episode(task, sim, KeyframeController(cell, kinematics), 5, make_policy), policies[-1]


def test_the_episode_survives_a_refusal_and_the_policy_is_asked_again(scene, cell, kinematics):
    result, policy = run(scene, cell, kinematics, refusals=1)
    assert result.success and result.failure is None
    assert len(result.refusals) == 1 and "refused" in result.refusals[0] and "out of reach" in result.refusals[0]
    assert policy.told == result.refusals
    assert len(result.keyframes) == 4  # every expert keyframe was executed, none lost to the refusal
    # The roles trace: the refused proposal in lower case, then each executed keyframe's primary arm.
    executed = "".join(keyframe.primary_arm[0].upper() for keyframe in result.keyframes)
    assert result.roles == executed[0].lower() + executed


def test_the_episode_fails_after_three_refusals_in_a_row(scene, cell, kinematics):
    result, policy = run(scene, cell, kinematics, refusals=MAX_REFUSALS_IN_A_ROW)
    assert not result.success
    assert len(result.refusals) == MAX_REFUSALS_IN_A_ROW == 3
    assert result.failure.startswith("3 refusals in a row, the last: keyframe 2 refused")
    assert result.keyframes == [] and len(result.roles) == 3 and result.roles.islower()
    # The arms held where they were (at home) meanwhile.
    np.testing.assert_allclose(scene[1].joint_positions(), cell.home.tolist() * 2, atol=0.02)
