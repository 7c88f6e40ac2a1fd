"""Every task: seeded randomisation inside its region, a success condition that the expert meets and
doing nothing does not, keyframes labelled with the primary arm, clear of the joint limits, idle
arms at the ready pose."""

import numpy as np
import pytest

import pa_bicoop_ros.sim  # noqa: F401  (sets the MUJOCO_GL default before mujoco is imported)

from pa_bicoop_ros.cell import ARM_SIDES
from pa_bicoop_ros.errors import InputError
from pa_bicoop_ros.geometry.se3 import transform_from_pose
from pa_bicoop_ros.kinematics.ik import ArmIK
from pa_bicoop_ros.sim.controller import KeyframeController
from pa_bicoop_ros.sim import episode
from pa_bicoop_ros.sim.episode import DoNothing, run_episode, start_episode
from pa_bicoop_ros.sim.experts import READY_JOINTS, make_expert
from pa_bicoop_ros.sim.simulation import CellSimulation, compile_cell_model
from pa_bicoop_ros.sim.task_registry import TASKS, make_task
from pa_bicoop_ros.sim.tasks.base import other_side

class RegionCorners:
    """Stands in for the episode's numpy Generator: every uniform draw is one end of its range and
    every integer draw (a role, an instruction) one end too, by a fixed pattern of bits."""

    def __init__(self, bits):
        self.bits, self.draws = bits, 0

    def _bit(self):
        bit = self.bits[self.draws % len(self.bits)]
        self.draws += 1
        return bit

    def uniform(self, low, high):
        return high if self._bit() else low

    def integers(self, n):
        return n - 1 if self._bit() else 0


# All low, all high, and x at one end with y and yaw at the other: for lift_tray those are the
# four hardest reaches (a handle swung towards its arm's base, or away to the far edge); the
# role-drawing tasks get each role at least once.
CORNERS = ((0,), (1,), (0, 1, 1), (1, 0, 0))
@pytest.fixture(scope="module", params=sorted(TASKS))
def scene(request, cell):
    task = make_task(request.param)
    return task, CellSimulation(cell, compile_cell_model(cell, task), task.graspables)


def test_the_four_rlbench2_style_tasks_are_there():
    assert set(TASKS) >= {"lift_tray", "push_box", "handover_item", "put_item_in_bin"}
    with pytest.raises(InputError, match="unknown task 'fold_towel'.*lift_tray"):
        make_task("fold_towel")


def test_randomisation_is_seeded_wide_and_inside_its_region(scene):
    task, sim = scene
    body, region = task.placed_body, task.region
    # +-3 cm in x and y (per role where roles are drawn: +-2 cm, the two mirrored halves span more).
    assert region.x[1] - region.x[0] >= 0.06 - 1e-9
    assert region.y[1] - region.y[0] >= (0.04 if task.draws_roles else 0.06) - 1e-9
    assert region.yaw_deg[1] - region.yaw_deg[0] >= 40.0
    assert region in task.regions().values()
    positions, instructions = [], set()
    for seed in (0, 1, 0, 2, 3, 4, 5):
        instruction = start_episode(task, sim, seed)
        assert instruction in task.episode_instructions(sim)
        instructions.add(instruction)
        positions.append(sim.body_pose(body)[:3, 3])
        assert not task.success(sim)  # a fresh scene is never already solved
    np.testing.assert_array_equal(positions[0], positions[2])
    assert np.linalg.norm(positions[0][:2] - positions[1][:2]) > 0.01  # really spread, not a centimetre
    spread = np.ptp(np.array(positions)[:, :2], axis=0)
    assert spread.min() > 0.01
    for position in positions:
        inside = [region.x[0] <= position[0] <= region.x[1] and r.y[0] <= position[1] <= r.y[1]
                  for r in (region, region.mirrored())]
        assert inside[0] or (task.draws_roles and inside[1])


def test_no_seed_starts_with_the_task_already_solved(scene):
    # handover_item's bar region comes within 2.5 cm of its mark's, inside the mark's 4 cm radius:
    # its seeds 23, 100037 and 200024 once drew solved scenes, and the expert "succeeded" at once.
    task, sim = scene
    for seed in (*range(40), 100037, 100089, 200024, 200036):
        start_episode(task, sim, seed)
        assert not task.success(sim), f"{task.name} seed {seed} starts solved"


def test_asymmetric_tasks_draw_both_roles_and_say_so(cell):
    for name, role in (("handover_item", "giver"), ("put_item_in_bin", "picker")):
        task = make_task(name)
        sim = CellSimulation(cell, compile_cell_model(cell, task), task.graspables)
        roles = set()
        for seed in range(8):
            start_episode(task, sim, seed)
            side = getattr(task, role)(sim)
            roles.add(side)
            assert f"{side} arm" in task.episode_instructions(sim)[0]
        assert roles == set(ARM_SIDES)


def test_the_expert_succeeds_on_the_regions_corners(scene, cell, kinematics, monkeypatch):
    task, sim = scene
    controller = KeyframeController(cell, kinematics)
    for bits in CORNERS:
        monkeypatch.setattr(episode.np.random, "default_rng", lambda seed, bits=bits: RegionCorners(bits))
        result = run_episode(task, sim, controller, 0, lambda s, _: make_expert(task, s, kinematics))
        assert result.success, f"{task.name} corner {bits}: {result.failure}"


def test_doing_nothing_does_not_succeed(scene, cell, kinematics):
    task, sim = scene
    result = run_episode(task, sim, KeyframeController(cell, kinematics), 3, lambda s, _: DoNothing())
    assert not result.success and result.keyframes == [] and result.failure is None


def test_the_scripted_expert_succeeds_through_ik_ruckig_and_safety(scene, cell, kinematics):
    task, sim = scene
    result = run_episode(task, sim, KeyframeController(cell, kinematics), 11, lambda s,
                         _: make_expert(task, s, kinematics))
    assert result.failure is None
    assert result.success
    assert result.duration_s < task.time_limit_s
    primaries = [keyframe.primary_arm for keyframe in result.keyframes]
    assert set(primaries) <= set(ARM_SIDES) and len(primaries) >= 3  # at least an approach, a contact, an act
    if task.draws_roles:  # asymmetric: the roles switch
        assert set(primaries) == set(ARM_SIDES)
        switches = sum(a != b for a, b in zip(primaries, primaries[1:]))
        assert switches >= 2


def _joint_margin(ik: ArmIK, target, cell) -> float:
    """How far inside its nearest joint limit (rad) the arm solves `target` from home."""
    result = ik.solve(transform_from_pose(target.position, target.quaternion_xyzw), cell.home)
    assert result.success, result.reason
    return ik.chain.limit_margin(result.q)


def test_the_experts_keyframes_keep_clear_of_the_joint_limits(scene, cell, kinematics):
    # A demonstration at a joint limit teaches a policy whose small errors cross it: the experts
    # pick the tilt with the most margin (low targets near the base bind the wrist pitch).
    task, sim = scene
    result = run_episode(task, sim, KeyframeController(cell, kinematics), 12, lambda s,
                         _: make_expert(task, s, kinematics))
    assert result.success
    solvers = {side: ArmIK(kinematics, side) for side in ARM_SIDES}
    margins = [_joint_margin(solvers[side], keyframe.arm(side),
                             cell) for keyframe in result.keyframes for side in ARM_SIDES]
    assert min(margins) >= 0.04


def test_an_idle_arm_waits_at_the_ready_pose_where_centimetre_errors_stay_reachable(cell, kinematics):
    task = make_task("handover_item")  # the taker has nothing to do until the bar is presented
    sim = CellSimulation(cell, compile_cell_model(cell, task), task.graspables)
    start_episode(task, sim, 0)
    taker = other_side(task.giver(sim))
    first = make_expert(task, sim, kinematics).next_keyframe(sim)
    ready = kinematics.tool_pose(taker, READY_JOINTS)
    np.testing.assert_allclose(first.arm(taker).position, ready[:3, 3], atol=1e-9)
    ik = ArmIK(kinematics, taker)
    for offset in np.vstack([np.eye(3), -np.eye(3)]) * 0.01:
        shifted = ready.copy()
        shifted[:3, 3] += offset
        assert ik.solve(shifted, cell.home).success
    above_home = kinematics.home_tool_poses()[taker].copy()
    above_home[2, 3] += 0.01
    assert not ik.solve(above_home, cell.home).success  # home, straight up, is the edge of the reach
