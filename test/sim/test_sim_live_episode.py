"""The live episode's bookkeeping when a policy drives through trajectory_node (sim_node's side)."""

import pa_bicoop_ros.sim  # noqa: F401  (sets the MUJOCO_GL default before mujoco is imported)

from pa_bicoop_ros.kinematics.cell_model import CellKinematics
from pa_bicoop_ros.sim.episode import MAX_REFUSALS_IN_A_ROW
from pa_bicoop_ros.sim.live_episode import LiveEpisode, TrajectoryReport
from pa_bicoop_ros.sim.simulation import CellSimulation, compile_cell_model
from pa_bicoop_ros.sim.task_registry import make_task


def policy_episode(cell):
    task = make_task("lift_tray")
    sim = CellSimulation(cell, compile_cell_model(cell, task), task.graspables)
    return LiveEpisode(task, sim, CellKinematics(cell), seed=0, expert=False)


def test_a_refused_keyframe_asks_the_policy_again_and_three_in_a_row_end_it(cell):
    episode = policy_episode(cell)
    episode.step(None, None, stamp_ns=1)
    for stamp in (10, 11):
        episode.step(TrajectoryReport("refused", "table: left tool below the margin", stamp), None, stamp_ns=stamp)
        episode.step(TrajectoryReport("refused", "table: left tool below the margin", stamp), None, stamp_ns=stamp)
    assert not episode.done  # two refusals (each reported more than once): the policy goes on
    episode.step(TrajectoryReport("moving", "", 12), None, stamp_ns=12)
    for stamp in range(13, 13 + MAX_REFUSALS_IN_A_ROW - 1):
        episode.step(TrajectoryReport("refused", "out of reach", stamp), None, stamp_ns=stamp)
    assert not episode.done  # a keyframe moved in between: the count started again
    episode.step(TrajectoryReport("refused", "out of reach", 20), None, stamp_ns=20)
    assert episode.done and not episode.success
    assert f"{MAX_REFUSALS_IN_A_ROW} keyframes refused in a row" in episode.reason and episode.keyframes == 1


def test_the_expert_waits_for_a_report_on_the_scene_and_on_each_keyframe_it_sends(cell):
    task = make_task("lift_tray")
    sim = CellSimulation(cell, compile_cell_model(cell, task), task.graspables)
    episode = LiveEpisode(task, sim, CellKinematics(cell), seed=0, expert=True, start_delay_s=0.0)
    assert episode.waiting_for_report(None)  # nothing heard since the reset
    idle = TrajectoryReport("idle", "", 0)
    assert not episode.waiting_for_report(idle)
    sent = episode.step(idle, None, stamp_ns=5)
    assert sent is not None and sent.stamp_ns == 5
    assert episode.waiting_for_report(idle)  # the report is still about no keyframe
    assert not episode.waiting_for_report(TrajectoryReport("moving", "", 5))
    assert not policy_episode(cell).waiting_for_report(None)  # a policy's keyframes are not the simulator's
