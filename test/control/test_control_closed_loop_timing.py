"""The whole control chain on a fake clock: KeyframeExecutor (trajectory_node's core) -> the stream of
joint commands -> BimanualDriver (dofbot_driver's core) -> simulated servos -> joint states back.

Late control cycles, slow keyframe handling and driver pauses from 20 ms to 1 s are put at the
fastest point of a motion with gripper phases. Neither safety layer may refuse the stack's own
plan, the arms must reach the goal, no servo may move faster than 1.1 x its joint's velocity
limit, and every command must be continuous with the one before (each layer judges that). The
driver that refuses a command must make trajectory_node's status say so, never "arrived".
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pa_bicoop_ros.cell import ARM_SIDES
from pa_bicoop_ros.control.gripper import ARM_JOINT_DOFS
from pa_bicoop_ros.control.keyframe_executor import ExecutorState, KeyframeExecutor
from pa_bicoop_ros.control.keyframe_solver import KeyframeSolver
from pa_bicoop_ros.control.safety import SafetyLayer, VerdictKind
from pa_bicoop_ros.control.trajectory import CellTrajectoryPlanner
from pa_bicoop_ros.hardware import DofbotArm, SimulatedServoBus
from pa_bicoop_ros.hardware.bimanual_driver import BimanualDriver

from test_control_keyframe_executor import REACH_LEFT, REACH_RIGHT, keyframe, target_from_joints

PERIOD = 0.02
TICK = 0.01  # the fake clock's resolution
LATENCY = 0.002  # a message from one process to the other
SPEED_WINDOW_S = 0.1


class FakeClock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


class Chain:
    """Both cores and the servos on one fake clock; `delays` say when each side runs."""

    def __init__(self, cell, kinematics) -> None:
        self.clock = FakeClock()
        self.buses = {side: SimulatedServoBus(time_constant_s=0.05, clock=self.clock) for side in ARM_SIDES}
        arms = {side: DofbotArm.from_arm_config(self.buses[side], cell.arms[side]) for side in ARM_SIDES}
        self.arms = arms
        self.driver = BimanualDriver(arms, SafetyLayer(cell, kinematics))
        self.executor = KeyframeExecutor(KeyframeSolver(cell, kinematics), CellTrajectoryPlanner(cell),
                                         SafetyLayer(cell, kinematics))
        self.velocity = self.driver.safety.limits.velocity
        self.in_flight: list[tuple[float, np.ndarray, float]] = []  # (arrives, positions, stamp)
        self.refusals: list[str] = []
        self.statuses: list[ExecutorState] = []
        self.max_speed_ratio = 0.0
        self.next_trajectory_cycle = 0.0
        self.next_driver_cycle = 0.0
        self._true: list[tuple[float, np.ndarray]] = []  # recent (time, true joints)

    def true_joints(self) -> np.ndarray:
        """The servos' true (unquantised) positions as joint angles."""
        return np.concatenate([self.arms[side].servo_map.to_joint_rad(self.buses[side].angles_deg)
                               for side in ARM_SIDES])

    def run_until(self, end_s: float, trajectory_delay=lambda t: 0.0, driver_delay=lambda t: 0.0,
                  planning: tuple | None = None) -> None:
        """Advance the clock to end_s. `planning`: (keyframe, start_s, handling_s) plans a keyframe
        begun at start_s and finished handling_s later, while the cycles go on."""
        request = None
        lead = 0.0
        while self.clock.now < end_s - 1e-9:
            now = self.clock.now
            if planning is not None:
                frame, start_s, handling_s = planning
                if request is None and now >= start_s:
                    request, finish_at = self.executor.begin_plan(frame, now, lead), now + handling_s
                if request is not None and now >= finish_at:
                    status = self.executor.finish_plan(self.executor.plan(request))
                    if status is None:  # too late for its splice time: begin again with a longer lead
                        lead = 2 * max(lead, handling_s)
                        request, planning = None, (frame, now, handling_s)
                    else:
                        request, planning = None, None
            if now >= self.next_driver_cycle - 1e-9:
                self._driver_cycle(now)
                self.next_driver_cycle = now + PERIOD + driver_delay(now)
            if now >= self.next_trajectory_cycle - 1e-9:
                self._trajectory_cycle(now)
                self.next_trajectory_cycle = now + PERIOD + trajectory_delay(now)
            self.clock.now = round(now + TICK, 9)

    def _trajectory_cycle(self, now: float) -> None:
        output = self.executor.step(now)
        self.statuses.append(output.status.state)
        if output.verdict.kind is VerdictKind.REFUSED:
            self.refusals.append(f"trajectory_node: {output.verdict.message}")
        if output.verdict.accepted:
            self.in_flight.append((now + LATENCY, output.verdict.target.copy(), now))

    def _driver_cycle(self, now: float) -> None:
        arrived = [message for message in self.in_flight if message[0] <= now]
        self.in_flight = [message for message in self.in_flight if message[0] > now]
        for _, positions, stamp in arrived:  # drained before the cycle judges
            self.driver.set_joint_command(positions, stamp, received_s=now)
        cycle = self.driver.cycle(now)
        if cycle.verdict.kind is VerdictKind.REFUSED:
            self.refusals.append(f"driver: {cycle.verdict.message}")
            if self.executor.status.state is ExecutorState.MOVING:
                self.executor.restart_from_measured(f"driver refused ({cycle.verdict.reason.value}): "
                                                    f"{cycle.verdict.message}")
        self.executor.observe_joint_state(cycle.measured, now)  # the driver's header stamp
        # The servos' speed over the last SPEED_WINDOW_S: the simulated servo restarts its ramp from
        # where it is at every write, so within one write its speed says nothing of the command's.
        true = self.true_joints()
        self._true.append((now, true))
        while len(self._true) > 1 and now - self._true[1][0] >= SPEED_WINDOW_S:
            self._true.pop(0)
        then, before = self._true[0]
        if now - then >= SPEED_WINDOW_S:
            speed = np.abs(true - before) / (now - then)
            self.max_speed_ratio = max(self.max_speed_ratio, float(np.max(speed / self.velocity)))


@pytest.fixture
def chain(cell, kinematics):
    return Chain(cell, kinematics)


def goal_keyframe(kinematics, stamp=1, closed=True):
    return keyframe(target_from_joints(kinematics, {"left": REACH_LEFT, "right": REACH_RIGHT}, gripper_closed=closed),
                    stamp=stamp)


def settle(chain, cell, kinematics, frame) -> float:
    """Plan `frame` from home at rest and return when its arm joints move fastest (the move phase,
    between the release and grasp phases)."""
    chain.run_until(0.2)
    assert chain.executor.on_keyframe(frame, chain.clock.now).state is ExecutorState.MOVING
    trajectory = chain.executor.trajectory
    samples = trajectory.sample(PERIOD)
    speed = np.abs(samples.velocities) / chain.velocity
    fastest = samples.times[int(np.argmax(speed[:, ARM_JOINT_DOFS].max(axis=1)))]  # the arms at full speed
    return chain.clock.now + PERIOD + fastest


def assert_arrives_unrefused(chain, frame, kinematics, end_s):
    """Run until the chain reports arrived (or end_s); nothing refused, the goal reached, no servo too fast."""
    while chain.clock.now < end_s and chain.executor.status.state is not ExecutorState.ARRIVED:
        chain.run_until(min(chain.clock.now + 0.5, end_s))
    chain.run_until(chain.clock.now + 0.3)  # and it stays there
    assert not chain.refusals, chain.refusals[:3]
    assert chain.executor.status.state is ExecutorState.ARRIVED, chain.executor.status
    goal = kinematics_goal(chain, frame)
    error = np.abs(chain.true_joints() - goal)
    if frame.left.gripper_closed:
        error[[5, 11]] = 0.0  # a closing gripper is exempt (it may stop on an object)
    assert np.degrees(error.max()) < 1.0
    assert chain.max_speed_ratio <= 1.1, chain.max_speed_ratio


def kinematics_goal(chain, frame):
    return chain.executor.solver.solve(frame, np.zeros(12)).target


DELAYS_S = [0.06, 0.3, 1.0]


@pytest.mark.parametrize("late_s", DELAYS_S)
def test_a_late_trajectory_cycle_at_full_speed(chain, cell, kinematics, late_s):
    frame = goal_keyframe(kinematics)
    fastest = settle(chain, cell, kinematics, frame)
    chain.run_until(fastest)
    chain.next_trajectory_cycle = fastest + late_s  # the control thread stalls for late_s
    assert_arrives_unrefused(chain, frame, kinematics, fastest + late_s + 8.0)


@pytest.mark.parametrize("pause_s", DELAYS_S)
def test_a_driver_pause_at_full_speed(chain, cell, kinematics, pause_s):
    frame = goal_keyframe(kinematics)
    fastest = settle(chain, cell, kinematics, frame)
    chain.run_until(fastest)
    chain.next_driver_cycle = fastest + pause_s  # the driver process stalls: its queue fills up
    assert_arrives_unrefused(chain, frame, kinematics, fastest + pause_s + 8.0)


@pytest.mark.parametrize("handling_s", DELAYS_S)
def test_a_slow_keyframe_handling_mid_motion(chain, cell, kinematics, handling_s):
    """A new keyframe (the same goal, gripper open: a different plan) arrives at the fastest point
    and takes handling_s to plan while the cycles go on streaming the motion in progress."""
    fastest = settle(chain, cell, kinematics, goal_keyframe(kinematics))
    chain.run_until(fastest)
    frame = goal_keyframe(kinematics, stamp=2, closed=False)
    chain.run_until(fastest + 4 * handling_s + 0.5, planning=(frame, fastest, handling_s))
    assert_arrives_unrefused(chain, frame, kinematics, fastest + handling_s + 8.0)


@settings(max_examples=3, deadline=None, derandomize=True)
@given(st.lists(st.floats(min_value=0.0, max_value=1.0), min_size=64, max_size=64),
       st.lists(st.floats(min_value=0.0, max_value=1.0), min_size=64, max_size=64))
def test_heavy_tailed_random_cycle_delays(cell, kinematics, trajectory_u, driver_u):
    """Both processes late by a Pareto-tailed amount every cycle (median ~2 ms, 5 % beyond 40 ms,
    up to 1 s)."""
    chain = Chain(cell, kinematics)
    frame = goal_keyframe(kinematics)
    settle(chain, cell, kinematics, frame)

    def pareto(samples):
        return lambda t: min(0.002 * ((1.0 - samples[int(t / PERIOD) % len(samples)] * 0.999) ** -1.1 - 1.0), 1.0)

    chain.run_until(chain.clock.now + 6.0, trajectory_delay=pareto(trajectory_u), driver_delay=pareto(driver_u))
    assert_arrives_unrefused(chain, frame, kinematics, chain.clock.now + 10.0)


def test_a_driver_refusal_is_reported_never_arrived(chain, cell, kinematics):
    """The driver's own safety (a stricter copy: its velocity limit below the plan's) refuses the
    motion: trajectory_node's status says refused, with the driver's reason, and never arrived."""
    strict = SafetyLayer(cell, kinematics)
    strict.limits.velocity[:] = 0.2  # the driver allows less than trajectory_node plans with
    chain.driver.safety = strict
    frame = goal_keyframe(kinematics)
    settle(chain, cell, kinematics, frame)
    chain.run_until(chain.clock.now + 6.0)
    assert any(r.startswith("driver:") for r in chain.refusals)
    assert ExecutorState.ARRIVED not in chain.statuses
    status = chain.executor.status
    assert status.state is ExecutorState.REFUSED and status.reason.startswith("driver refused (velocity_limit)")
