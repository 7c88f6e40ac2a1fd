"""The safety layer: the last check every joint command of both arms passes before a servo sees it.

Once per control cycle the driver hands `SafetyLayer.check` the newest command (twelve positions
in `CellConfig.joint_names` order, optional velocities) and the time; the verdict says what to
send now:

- ACCEPTED: the command, possibly clamped into the joint limits (`clamped` names the joints).
- REFUSED: the command broke a rule (`reason`, and a message naming the joint or link and values).
- HOLD: the watchdog fired: joint states stale or missing, or no fresh command.
- STOPPED: the e-stop is engaged (`engage_estop` ... `release_estop`).

Every verdict but ACCEPTED carries a hold target for both arms, so they stop where they were
told to be: the last accepted command (a servo lags its command, so its measured position is
behind it while moving, and holding there would be a jump back); the last finite measured
position (clamped into the limits) when no command was ever accepted or after the e-stop, latched
when holding begins so the arms do not creep after a drifting measurement. It is None only while
no joint state has ever arrived (send nothing then).

Time, as a trajectory controller treats it: every command is judged against the last accepted
command over their real stamp interval. Up to the command gap G (`command_timeout_s`) a late
command is a longer interval, not a discontinuity: its step may be as many periods' worth as the
interval holds, and velocity, acceleration and jerk are divided differences over the real stamps.
After a longer gap (a stalled producer, a hold, a refusal) the next command is judged as a
motion from rest: at the last accepted command, or at the measured position (a stop where the
arms are is never unsafe), whichever it is nearer; so a motion re-planned from rest passes and
one that resumes at speed is refused. From a measured position only the step and its speed over
one period are judged (a motion planned from one reading starts a servo count from the next).

Rules, in order: shape, finite values, joint limits (clamped within `limit_tolerance_rad`, refused
beyond), the step over the interval, velocity, acceleration and jerk (limits from the cell plus
`dynamics_margin`), both tools and all links above the table, both tools inside the workspace,
and a minimum distance between the two arms' link capsules. Below that distance (tracking can
leave the arms closer than any plan took them) a configuration still passes when the arms are no
closer than at the one before it, the last accepted command or a planned motion's previous
sample: moving them apart is the way out, and refusing it would hold them there for good.
Acceleration and jerk are judged over commanded samples only: a difference with a measured
position would turn one count of servo noise into a jerk of hundreds of rad/s^3.

Freshness: a command is judged fresh by when it was received (`JointCommand.received_s`, for a
driver that drains its queue before judging), else by its stamp; a joint state by its stamp.

`check_configuration` applies the rules that hold for one configuration on its own (values, limits,
table, workspace, arm distance) without touching any state; `check_configurations` applies them
to every sample of a planned motion at once (vectorised), before the motion starts; its first
sample is where the arms are. Capsules are checked at the sampled configurations, not swept
between them; at the step limit a link moves at most a few millimetres per cycle.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from enum import Enum
from typing import NamedTuple

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from pa_bicoop_ros.cell.cell_file import SafetyLimits
from pa_bicoop_ros.cell.config import ARM_JOINTS, ARM_SIDES, CellConfig
from pa_bicoop_ros.configuration import Positive, validated
from pa_bicoop_ros.control.trajectory import CellJointLimits
from pa_bicoop_ros.geometry.rotations import euler_to_matrix
from pa_bicoop_ros.geometry.se3 import apply, compose, make_transform
from pa_bicoop_ros.kinematics.cell_model import CellKinematics
from pa_bicoop_ros.kinematics.cell_urdf import read_arm_urdf

CELL_JOINTS = 2 * len(ARM_JOINTS)
# The table top is the cell frame's z = 0 plane (config/cell.yaml).
TABLE_HEIGHT_M = 0.0


class SafetyParameters(SafetyLimits):
    """The limits one safety layer applies: the cell file's `safety:` section (`from_cell`, the one
    source of their values, config/cell.yaml says what each means) and the node's control period."""

    control_period_s: Positive = 0.02  # one check per cycle; the first step after a hold is judged over it

    @classmethod
    def from_cell(cls, cell: CellConfig, **overrides) -> SafetyParameters:
        """The cell file's `safety:` section, with e.g. a node's control_period_s or a test's changes."""
        section = cell.safety.model_dump(include=set(SafetyLimits.model_fields))
        return validated(cls, {**section, **overrides}, f"{cell.source} safety parameters")


class VerdictKind(Enum):
    ACCEPTED = "accepted"
    REFUSED = "refused"
    HOLD = "hold"
    STOPPED = "stopped"


class SafetyReason(Enum):
    MALFORMED = "malformed"
    NON_FINITE = "non_finite"
    JOINT_LIMIT = "joint_limit"
    STEP_LIMIT = "step_limit"
    VELOCITY_LIMIT = "velocity_limit"
    ACCELERATION_LIMIT = "acceleration_limit"
    JERK_LIMIT = "jerk_limit"
    TABLE = "table"
    WORKSPACE = "workspace"
    ARM_DISTANCE = "arm_distance"
    NO_JOINT_STATE = "no_joint_state"
    STALE_JOINT_STATE = "stale_joint_state"
    NO_FRESH_COMMAND = "no_fresh_command"
    ESTOP = "estop"


@dataclass(frozen=True, eq=False)
class JointCommand:
    """Twelve joint positions (cell order, radians), when they were produced, optional velocities."""

    positions: ArrayLike
    stamp_s: float  # on the same monotonic clock as the `now_s` given to `check`
    velocities: ArrayLike | None = None
    received_s: float | None = None  # when the consumer took it from its queue (freshness); None: stamp_s


@dataclass(frozen=True, eq=False)
class SafetyVerdict:
    kind: VerdictKind
    target: np.ndarray | None  # the twelve positions to send now; None: send nothing
    reason: SafetyReason | None  # None only when accepted
    message: str
    clamped: tuple[str, ...] = ()  # joints clamped into their limits (accepted only)

    @property
    def accepted(self) -> bool:
        return self.kind is VerdictKind.ACCEPTED


class SafetyRefusal(NamedTuple):
    """Why a command or configuration breaks a rule: the rule, and the joint or link with its values."""

    reason: SafetyReason
    message: str


# --- capsules around the links ---------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class LinkCapsule:
    """A segment swept by a sphere, fixed to one joint frame of the cell model."""

    name: str  # the link it covers, e.g. left_link3, or left_gripper
    joint_id: int  # Pinocchio joint whose frame carries it (0: the fixed cell)
    start: np.ndarray  # (3,) segment ends in that joint's frame
    end: np.ndarray
    radius: float
    # Must its surface stay above the table? Not the base, which stands on it, nor the fingers, which
    # grasp from it: the tool's own floor margin covers them.
    above_table: bool


def arm_capsules(kinematics: CellKinematics, side: str, gripper_radius_m: float) -> tuple[LinkCapsule, ...]:
    """Capsules around one arm's links, from the URDF's collision geometry, plus one for the fingers."""
    model = kinematics.model
    arm_urdf = read_arm_urdf(kinematics.cell)
    arm = kinematics.cell.arms[side]
    capsules = []
    for link in arm_urdf.robot.findall("link"):
        name = arm.frame(link.get("name"))
        frame = model.frames[model.getFrameId(name)]
        for collision in link.findall("collision"):
            shape_in_link, shape_ends, radius = _collision_capsule(collision, name)
            ends = apply(compose(frame.placement.homogeneous, shape_in_link), shape_ends)
            # The base stands on the table; every link that moves must stay off it.
            moving = frame.parentJoint != 0
            capsules.append(LinkCapsule(name, int(frame.parentJoint), ends[0], ends[1], radius, moving))
    # From the wrist-roll joint to the gripping point: the fingers, open or closed.
    tool = model.frames[kinematics.tool_frame_ids[side]]
    capsules.append(
        LinkCapsule(
            name=arm.frame("gripper"),
            joint_id=int(tool.parentJoint),
            start=np.zeros(3),
            end=tool.placement.translation.copy(),
            radius=gripper_radius_m,
            above_table=False,
        )
    )
    return tuple(capsules)


def _collision_capsule(collision: ET.Element, link: str) -> tuple[np.ndarray, np.ndarray, float]:
    """A capsule enclosing one collision shape: the shape's pose in the link, (2, 3) segment ends, radius."""
    origin = collision.find("origin")
    xyz = np.array((origin.get("xyz", "0 0 0") if origin is not None else "0 0 0").split(), dtype=np.float64)
    rpy = np.array((origin.get("rpy", "0 0 0") if origin is not None else "0 0 0").split(), dtype=np.float64)
    # URDF rpy are fixed-axis x-y-z rotations: the project's Euler convention.
    shape_in_link = make_transform(euler_to_matrix(np.degrees(rpy)), xyz)
    geometry = collision.find("geometry")
    shape = geometry[0] if geometry is not None and len(geometry) else None
    if shape is not None and shape.tag == "cylinder":
        half_length, radius = float(shape.get("length")) / 2, float(shape.get("radius"))
        axis = np.array([0.0, 0.0, half_length])
    elif shape is not None and shape.tag == "box":
        size = np.array(shape.get("size").split(), dtype=np.float64)
        longest = int(np.argmax(size))
        # Along the longest edge, wide enough to enclose the cross-section's corners.
        axis = np.zeros(3)
        axis[longest] = size[longest] / 2
        radius = float(np.linalg.norm(np.delete(size, longest))) / 2
    elif shape is not None and shape.tag == "sphere":
        axis, radius = np.zeros(3), float(shape.get("radius"))
    else:
        tag = shape.tag if shape is not None else "nothing"
        raise ValueError(f"{link}: collision geometry <{tag}> has no capsule; use a cylinder, box or sphere")
    return shape_in_link, np.stack([-axis, axis]), radius


def segment_distances(p0: np.ndarray, p1: np.ndarray, q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """Shortest distances between segments [p0, p1] and [q0, q1] (..., 3), broadcast over leading axes.

    The closest points of the two lines, clamped to the segments, re-solving the first segment's
    parameter when the second's is clamped; zero-length segments (spheres) are handled.
    """
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    a = np.sum(d1 * d1, axis=-1)
    e = np.sum(d2 * d2, axis=-1)
    b = np.sum(d1 * d2, axis=-1)
    c = np.sum(d1 * r, axis=-1)
    f = np.sum(d2 * r, axis=-1)
    tiny = 1e-15
    a_safe, e_safe = np.where(a > tiny, a, 1.0), np.where(e > tiny, e, 1.0)
    denominator = a * e - b * b
    parallel = denominator <= 1e-12 * a * e
    s = np.where(parallel, 0.0, np.clip((b * f - c * e) / np.where(parallel, 1.0, denominator), 0.0, 1.0))
    t = (b * s + f) / e_safe
    # The second parameter clamped to an end: the first is re-solved against that end point.
    s = np.where(t < 0, np.clip(-c / a_safe, 0.0, 1.0), s)
    s = np.where(t > 1, np.clip((b - c) / a_safe, 0.0, 1.0), s)
    t = np.clip(t, 0.0, 1.0)
    # Degenerate segments: a point's parameter is 0, the other segment's is its projection.
    point_second = e <= tiny
    s = np.where(point_second, np.clip(-c / a_safe, 0.0, 1.0), s)
    t = np.where(point_second, 0.0, t)
    point_first = a <= tiny
    t = np.where(point_first, np.clip(f / e_safe, 0.0, 1.0), t)
    s = np.where(point_first, 0.0, s)
    gap = (p0 + d1 * s[..., None]) - (q0 + d2 * t[..., None])
    return np.linalg.norm(gap, axis=-1)


class PlacedCapsules(NamedTuple):
    """Capsules and tools in the cell frame, for one configuration or (with a leading axis) many."""

    ends: np.ndarray  # (..., n, 2, 3): both segment ends of every capsule
    tools: np.ndarray  # (..., 2, 3): each arm's tool (gripping point) in ARM_SIDES order


class CellCapsules:
    """Both arms' capsules, placed in the cell frame for configurations with the cell's Pinocchio model."""

    def __init__(self, kinematics: CellKinematics, gripper_radius_m: float) -> None:
        self.kinematics = kinematics
        self.model = kinematics.model
        per_arm = {side: arm_capsules(kinematics, side, gripper_radius_m) for side in ARM_SIDES}
        self.capsules: tuple[LinkCapsule, ...] = sum(per_arm.values(), ())
        self.names = tuple(c.name for c in self.capsules)
        self.radii = np.array([c.radius for c in self.capsules])
        self.above_table = np.array([c.above_table for c in self.capsules])
        arm_index = np.repeat(np.arange(len(ARM_SIDES)), [len(per_arm[side]) for side in ARM_SIDES])
        self.left = np.flatnonzero(arm_index == 0)
        self.right = np.flatnonzero(arm_index == 1)
        tools = [self.model.frames[kinematics.tool_frame_ids[side]] for side in ARM_SIDES]
        self._joint_of_capsule = np.array([c.joint_id for c in self.capsules])
        self._local_ends = np.array([[c.start, c.end] for c in self.capsules])
        self._joint_of_tool = np.array([int(t.parentJoint) for t in tools])
        self._local_tools = np.array([t.placement.translation for t in tools])
        self._chain = _RevoluteChain(self.model, int(max(self._joint_of_capsule.max(), self._joint_of_tool.max())))

    def place(self, q_cell: np.ndarray) -> PlacedCapsules:
        """Every capsule and both tools in the cell frame, for the twelve cell joints."""
        placed = self.place_all(np.asarray(q_cell)[None])
        return PlacedCapsules(placed.ends[0], placed.tools[0])

    def place_all(self, q_cells: np.ndarray) -> PlacedCapsules:
        """`place` for (k, 12) configurations at once, vectorised over them."""
        q_cells = np.asarray(q_cells, dtype=np.float64)
        joints = len(ARM_JOINTS)
        q = np.stack([self.kinematics.configuration(q[:joints], q[joints:]) for q in q_cells])
        rotations, translations = self._chain.world_placements(q)
        r, t = rotations[:, self._joint_of_capsule], translations[:, self._joint_of_capsule]
        ends = np.einsum("knij,nej->knei", r, self._local_ends) + t[:, :, None, :]
        r, t = rotations[:, self._joint_of_tool], translations[:, self._joint_of_tool]
        tools = np.einsum("knij,nj->kni", r, self._local_tools) + t
        return PlacedCapsules(ends, tools)


_JOINT_AXES = {"JointModelRX": (1.0, 0.0, 0.0), "JointModelRY": (0.0, 1.0, 0.0), "JointModelRZ": (0.0, 0.0, 1.0)}


class _RevoluteChain:
    """Forward kinematics of a Pinocchio model's revolute joints for many configurations at once.

    Pinocchio answers one configuration per call, and reading its placements back costs more than
    computing them: a planned motion's 150-200 samples took 10 ms that way, 1 ms in one batch.
    Equal to `pinocchio.forwardKinematics` (the tests compare them).
    """

    def __init__(self, model: pin.Model, last_joint: int) -> None:
        self.parents = [int(model.parents[j]) for j in range(last_joint + 1)]
        self.local_placements = np.array([model.jointPlacements[j].homogeneous for j in range(1, last_joint + 1)])
        q_index, axes = [], []
        for j in range(1, last_joint + 1):
            joint = model.joints[j]
            name = joint.shortname()
            if name in _JOINT_AXES:
                axis = np.array(_JOINT_AXES[name])
            elif name == "JointModelRevoluteUnaligned":
                axis = np.array(joint.axis, dtype=np.float64)
            else:
                raise ValueError(f"joint {model.names[j]} is a {name}: only revolute joints are supported")
            q_index.append(int(joint.idx_q))
            axes.append(axis / np.linalg.norm(axis))
        self.q_index = np.array(q_index)
        axes = np.array(axes)
        # Rodrigues per joint: R = I + sin(q) K + (1 - cos(q)) K^2, K the axis' cross-product matrix.
        cross = np.zeros((len(axes), 3, 3))
        cross[:, 0, 1], cross[:, 0, 2], cross[:, 1, 2] = -axes[:, 2], axes[:, 1], -axes[:, 0]
        cross -= cross.transpose(0, 2, 1)
        self._cross, self._cross2 = cross, cross @ cross

    def world_placements(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(k, joints, 3, 3) rotations and (k, joints, 3) translations of every joint frame in the world."""
        angles = q[:, self.q_index][..., None, None]  # (k, joints - 1, 1, 1)
        rotations = np.zeros((len(q), len(self.q_index), 4, 4))
        rotations[..., :3, :3] = np.eye(3) + np.sin(angles) * self._cross + (1.0 - np.cos(angles)) * self._cross2
        rotations[..., 3, 3] = 1.0
        local = self.local_placements @ rotations
        world = np.empty((len(q), len(self.parents), 4, 4))
        world[:, 0] = np.eye(4)
        for j in range(1, len(self.parents)):
            world[:, j] = world[:, self.parents[j]] @ local[:, j - 1]
        return world[..., :3, :3], world[..., :3, 3]


# --- the layer -------------------------------------------------------------------------------


class _Sample(NamedTuple):
    positions: np.ndarray
    stamp_s: float


def _finite_derivatives(samples: list[_Sample]) -> list[np.ndarray]:
    """The newest velocity, acceleration and jerk of a few stamped samples (as many as they allow).

    Newton divided differences on the samples' own, possibly uneven, stamps: the k-th difference
    times k! is the k-th derivative of the polynomial through the last k + 1 samples, exact for any
    spacing, so a late cycle is not read as a burst of acceleration.
    """
    values = [sample.positions for sample in samples]
    times = [sample.stamp_s for sample in samples]
    derivatives = []
    for order in range(1, len(samples)):
        values = [(b - a) / (times[i + order] - times[i]) for i, (a, b) in enumerate(zip(values, values[1:]))]
        derivatives.append(values[-1] * math.factorial(order))
    return derivatives


class _Geometry(NamedTuple):
    """What the geometry rules look at, for k configurations."""

    tools: np.ndarray  # (k, 2, 3) both tools in the cell frame
    lowest: np.ndarray  # (k, n) each capsule's lowest surface point (inf: may touch the table)
    tools_inside: np.ndarray  # (k, 2) whether each tool lies inside the workspace
    clearance: np.ndarray  # (k, left, right) surface distances between the arms' capsules


_CLEARANCE_TOLERANCE_M = 1e-6  # below the minimum, "no closer" up to rounding (a joint that does not move them)


class SafetyLayer:
    """Checks every joint command of both arms; holds and stops them when it must."""

    def __init__(
        self, cell: CellConfig, kinematics: CellKinematics, parameters: SafetyParameters | None = None
    ) -> None:
        self.cell = cell
        self.parameters = parameters or SafetyParameters.from_cell(cell)
        self.limits = CellJointLimits.from_cell(cell)
        self.capsules = CellCapsules(kinematics, self.parameters.gripper_radius_m)
        self._max_step = np.tile(np.asarray(self.parameters.max_step_rad, dtype=np.float64), 2)
        self._measured: np.ndarray | None = None
        self._measured_stamp = -math.inf
        self._latched_measured: np.ndarray | None = None  # the hold target when no command applies
        # Accepted commands with distinct stamps, newest last (a motion from rest starts with
        # samples at rest before it); empty before the first and after the e-stop.
        self._history: list[_Sample] = []
        self._estop_reason: str | None = None

    # --- inputs ----------------------------------------------------------------------------

    def observe_joint_state(self, positions: ArrayLike, stamp_s: float) -> bool:
        """Record the measured twelve positions; a non-finite state is ignored (so the watchdog ages)."""
        positions = np.asarray(positions, dtype=np.float64)
        if positions.shape != (CELL_JOINTS,):
            raise ValueError(f"a joint state of the cell has {CELL_JOINTS} positions, got {positions.shape}")
        if not np.all(np.isfinite(positions)):
            return False
        self._measured = positions.copy()
        self._measured_stamp = float(stamp_s)
        return True

    def engage_estop(self, reason: str = "e-stop") -> None:
        """Every following verdict is STOPPED, both arms holding where they are, until `release_estop`."""
        self._estop_reason = reason

    def release_estop(self) -> None:
        self._estop_reason = None

    def forget_commands(self) -> None:
        """Judge the next command as a motion from rest where the arms are measured: after teach
        mode or anything else that moved them while no command applied."""
        self._history = []
        self._latched_measured = None

    @property
    def estopped(self) -> bool:
        return self._estop_reason is not None

    @property
    def last_accepted(self) -> np.ndarray | None:
        """The newest accepted command's positions (None: none since the start or the e-stop)."""
        return self._history[-1].positions.copy() if self._history else None

    # --- the check -------------------------------------------------------------------------

    def check(self, command: JointCommand | None, now_s: float) -> SafetyVerdict:
        """The verdict on the newest command (None: none has arrived) at time `now_s`."""
        p = self.parameters
        if self._estop_reason is not None:
            self._history = []  # the arms stop where they are: no command of before applies
            message = f"{self._estop_reason}: both arms stopped until released"
            return self._hold(VerdictKind.STOPPED, SafetyReason.ESTOP, message)
        if self._measured is None:
            return self._hold(VerdictKind.HOLD, SafetyReason.NO_JOINT_STATE, "no joint state received yet")
        state_age = now_s - self._measured_stamp
        if state_age > p.joint_state_timeout_s:
            message = f"the last joint state is {state_age:.3f} s old (timeout {p.joint_state_timeout_s:g} s)"
            return self._hold(VerdictKind.HOLD, SafetyReason.STALE_JOINT_STATE, message)
        if command is None:
            return self._hold(VerdictKind.HOLD, SafetyReason.NO_FRESH_COMMAND, "no command received yet")
        received = command.stamp_s if command.received_s is None else command.received_s
        command_age = now_s - received
        if command_age > p.command_timeout_s:
            message = f"the newest command is {command_age:.3f} s old (timeout {p.command_timeout_s:g} s)"
            return self._hold(VerdictKind.HOLD, SafetyReason.NO_FRESH_COMMAND, message)
        outcome = self._judge(command)
        if isinstance(outcome, SafetyRefusal):
            return self._hold(VerdictKind.REFUSED, outcome.reason, outcome.message)
        positions, clamped, history = outcome
        self._history = history
        self._latched_measured = None
        message = "accepted"
        if clamped:
            message += "; clamped into the joint limits: " + ", ".join(clamped)
        return SafetyVerdict(VerdictKind.ACCEPTED, positions.copy(), None, message, clamped)

    def _hold(self, kind: VerdictKind, reason: SafetyReason, message: str) -> SafetyVerdict:
        if self._history:
            target, where = self._history[-1].positions, "the last accepted command"
        else:
            if self._latched_measured is None and self._measured is not None:
                self._latched_measured = np.clip(self._measured, self.limits.lower, self.limits.upper)
            target, where = self._latched_measured, "the last measured position"
        if target is None:
            return SafetyVerdict(kind, None, reason, f"{message}; no position known, send nothing")
        return SafetyVerdict(kind, target.copy(), reason, f"{message}; holding at {where}")

    def check_configuration(self, positions: ArrayLike, previous: ArrayLike | None = None) -> SafetyRefusal | None:
        """The rules one configuration of both arms must pass on its own.

        Shape, finite values, joint limits (within the tolerance is fine: a command would be
        clamped), both tools and all links above the table, both tools in the workspace, the
        minimum distance between the arms, or with `previous` (the configuration a motion comes
        from) arms no closer than there. None when all pass. Changes no state.
        """
        positions = np.array(positions, dtype=np.float64)
        refusal = self._check_values("position", positions) or self._check_joint_limits(positions)
        if refusal is not None:
            return refusal
        if previous is not None:
            previous = np.clip(np.asarray(previous, dtype=np.float64), self.limits.lower, self.limits.upper)
        return self._check_geometry(np.clip(positions, self.limits.lower, self.limits.upper), previous)

    def check_configurations(self, positions: ArrayLike) -> tuple[int, SafetyRefusal] | None:
        """`check_configuration` for every row of (k, 12) samples at once (a planned motion, its
        first row where the arms are, each row's previous the row before): None when all pass,
        else the first failing sample's index and its refusal."""
        positions = np.asarray(positions, dtype=np.float64)
        if positions.ndim != 2 or positions.shape[1] != CELL_JOINTS:
            return 0, SafetyRefusal(SafetyReason.MALFORMED,
                                    f"samples must have shape (k, {CELL_JOINTS}), got {positions.shape}")
        tolerance = self.parameters.limit_tolerance_rad
        bad = ~np.isfinite(positions).all(axis=1)
        bad |= ((positions < self.limits.lower - tolerance) | (positions > self.limits.upper + tolerance)).any(axis=1)
        clipped = np.clip(np.nan_to_num(positions), self.limits.lower, self.limits.upper)
        bad |= self._motion_geometry_violations(self._measure_geometry(clipped))
        if not bad.any():
            return None
        first = int(np.argmax(bad))
        previous = positions[max(first - 1, 0)]
        return first, self.check_configuration(positions[first], previous)  # the same rule, with its message

    # --- the rules -------------------------------------------------------------------------

    def _judge(self, command: JointCommand) -> SafetyRefusal | tuple[np.ndarray, tuple[str, ...], list[_Sample]]:
        positions = np.array(command.positions, dtype=np.float64)
        velocities = None if command.velocities is None else np.array(command.velocities, dtype=np.float64)
        refusal = self._check_values("position", positions)
        if refusal is None and velocities is not None:
            refusal = self._check_values("velocity", velocities)
        if refusal is None:
            refusal = self._check_joint_limits(positions)
        if refusal is not None:
            return refusal
        clamped_mask = (positions < self.limits.lower) | (positions > self.limits.upper)
        clamped = tuple(self.limits.names[i] for i in np.flatnonzero(clamped_mask))
        positions = np.clip(positions, self.limits.lower, self.limits.upper)
        outcome = self._check_motion(positions, velocities, float(command.stamp_s))
        if isinstance(outcome, SafetyRefusal):
            return outcome
        before = self._history[-1].positions if self._history else np.clip(self._measured, self.limits.lower,
                                                                           self.limits.upper)
        refusal = self._check_geometry(positions, before)
        return refusal if refusal is not None else (positions, clamped, outcome)

    def _check_values(self, label: str, values: np.ndarray) -> SafetyRefusal | None:
        if values.shape != (CELL_JOINTS,):
            message = f"a command has {CELL_JOINTS} {label} values, got shape {values.shape}"
            return SafetyRefusal(SafetyReason.MALFORMED, message)
        if not np.all(np.isfinite(values)):
            bad = int(np.flatnonzero(~np.isfinite(values))[0])
            return SafetyRefusal(SafetyReason.NON_FINITE, f"{self.limits.names[bad]} {label} is {values[bad]}")
        return None

    def _check_joint_limits(self, positions: np.ndarray) -> SafetyRefusal | None:
        tolerance = self.parameters.limit_tolerance_rad
        below, above = self.limits.lower - positions, positions - self.limits.upper
        excess = np.maximum(below, above)
        i = int(np.argmax(excess))
        if excess[i] <= tolerance:
            return None
        side, limit = ("lower", self.limits.lower[i]) if below[i] > 0 else ("upper", self.limits.upper[i])
        return SafetyRefusal(
            SafetyReason.JOINT_LIMIT,
            f"{self.limits.names[i]} = {positions[i]:.4f} rad is beyond its {side} limit {limit:.4f} rad "
            f"by {excess[i]:.4f} rad (tolerance {tolerance:g} rad)",
        )

    def _check_motion(
        self, positions: np.ndarray, velocities: np.ndarray | None, stamp_s: float
    ) -> SafetyRefusal | list[_Sample]:
        """The step and the dynamics of this command after the accepted ones; the new history."""
        p = self.parameters
        period = p.control_period_s
        scale = 1.0 + p.dynamics_margin
        limits = self.limits
        history = self._history
        interval = stamp_s - history[-1].stamp_s if history else math.inf
        from_measured = False
        if interval > p.command_timeout_s:
            # A motion from rest, at the last accepted command or where the arms are measured.
            history, from_measured = self._rest_before(positions, stamp_s)
            interval = period
        elif interval <= 0:
            # Seen before (a consumer whose cycle is not in step with its producer, a re-check):
            # no new sample of the motion, so only its step from the last one is judged.
            step = positions - history[-1].positions
            ratio = np.abs(step) / self._max_step
            i = int(np.argmax(ratio))
            if ratio[i] > 1.0:
                message = (f"{limits.names[i]} would step in one cycle by {step[i]:+.4f} rad "
                           f"(limit {self._max_step[i]:.4f} rad)")
                return SafetyRefusal(SafetyReason.STEP_LIMIT, message)
            return history
        # The step limit is per control period: a late command has moved on by as many periods'
        # worth as its interval holds (up to the gap G; velocity is judged over it below).
        step = positions - history[-1].positions
        checks = [(SafetyReason.STEP_LIMIT, step, self._max_step * max(interval / period, 1.0),
                   "would step in one cycle by", "rad")]
        max_velocity = limits.velocity * scale
        if velocities is not None:
            checks.append((SafetyReason.VELOCITY_LIMIT, velocities, max_velocity, "is commanded at", "rad/s"))
        if from_measured:
            # A measurement is no commanded sample: from it the step is judged, and its speed over
            # one period, but not as acceleration and jerk, where one count of servo noise (or a
            # reading newer than the one the motion was planned from) is hundreds of rad/s^3. The
            # motion's dynamics are judged from rest at this command on.
            checks.append((SafetyReason.VELOCITY_LIMIT, step / period, max_velocity, "would move at", "rad/s"))
            history = [_Sample(positions, sample.stamp_s) for sample in history]
        # Divided differences over the commands' own stamps: a cycle that runs late does not read
        # as a burst of acceleration.
        new_history = (history + [_Sample(positions, stamp_s)])[-4:]
        named = (
            (SafetyReason.VELOCITY_LIMIT, max_velocity, "would move at", "rad/s"),
            (SafetyReason.ACCELERATION_LIMIT, limits.acceleration * scale, "would accelerate at", "rad/s^2"),
            (SafetyReason.JERK_LIMIT, limits.jerk * scale, "would jerk at", "rad/s^3"),
        )
        for (reason, bound, verb, unit), values in zip(named, _finite_derivatives(new_history)):
            checks.append((reason, values, bound, verb, unit))
        for reason, values, bound, verb, unit in checks:
            ratio = np.abs(values) / bound
            i = int(np.argmax(ratio))
            if ratio[i] > 1.0:
                message = f"{limits.names[i]} {verb} {values[i]:+.4f} {unit} (limit {bound[i]:.4f} {unit})"
                return SafetyRefusal(reason, message)
        return new_history[-3:]

    def _rest_before(self, positions: np.ndarray, stamp_s: float) -> tuple[list[_Sample], bool]:
        """Samples at rest in the three periods before `stamp_s`, at whichever of the last accepted
        command (or the latched hold position) and the measured position `positions` is nearer (the
        command on a tie); and whether that is a measurement (the latched hold position is one)."""
        # (positions, whether they were measured), the command first so that it wins a tie.
        if self._history:
            candidates = [(self._history[-1].positions, False)]
        else:
            candidates = [(self._latched_measured, True)]
        candidates = [(q, measured) for q, measured in [*candidates, (self._measured, True)] if q is not None]
        nearest, measured = min(candidates, key=lambda c: float(np.max(np.abs(positions - c[0]) / self._max_step)))
        period = self.parameters.control_period_s
        return [_Sample(nearest, stamp_s - k * period) for k in (3, 2, 1)], measured

    def _measure_geometry(self, positions: np.ndarray) -> _Geometry:
        """The geometry rules' quantities for (k, 12) in-limit configurations, all at once."""
        capsules = self.capsules
        placed = capsules.place_all(positions)
        lowest = np.where(capsules.above_table, placed.ends[..., 2].min(axis=2) - capsules.radii, np.inf)
        left, right = placed.ends[:, capsules.left], placed.ends[:, capsules.right]
        clearance = segment_distances(left[:, :, None, 0], left[:, :, None, 1], right[:, None, :, 0],
                                      right[:, None, :, 1])
        clearance -= capsules.radii[capsules.left][:, None] + capsules.radii[capsules.right][None, :]
        return _Geometry(placed.tools, lowest, self.cell.safety.workspace.contains(placed.tools), clearance)

    def _motion_geometry_violations(self, geometry: _Geometry) -> np.ndarray:
        """(k,): whether each sample of a planned motion breaks a geometry rule, the arms' distance
        judged against the sample before (the first sample is where the arms are)."""
        p = self.parameters
        bad = (geometry.tools[..., 2] < TABLE_HEIGHT_M + p.tool_floor_margin_m).any(axis=1)
        bad |= (geometry.lowest < TABLE_HEIGHT_M).any(axis=1)
        bad |= ~geometry.tools_inside.all(axis=1)
        closest = geometry.clearance.min(axis=(1, 2))
        before = np.concatenate([closest[:1], closest[:-1]])
        return bad | ((closest < p.min_arm_distance_m) & (closest < before - _CLEARANCE_TOLERANCE_M))

    def _check_geometry(self, positions: np.ndarray, previous: np.ndarray | None = None) -> SafetyRefusal | None:
        """The first geometry rule one in-limit configuration breaks, naming the tool or links and
        values (`previous`: the in-limit configuration the motion comes from; None: none)."""
        p = self.parameters
        capsules = self.capsules
        geometry = self._measure_geometry(positions[None] if previous is None else np.stack([positions, previous]))
        tools, lowest, inside, clearance = (values[0] for values in geometry)
        previous_clearance = None if previous is None else float(geometry.clearance[1].min())
        for side, tool in zip(ARM_SIDES, tools):
            if tool[2] < TABLE_HEIGHT_M + p.tool_floor_margin_m:
                message = f"{side} tool at z = {tool[2]:.4f} m is below the table margin {p.tool_floor_margin_m:g} m"
                return SafetyRefusal(SafetyReason.TABLE, message)
        i = int(np.argmin(lowest))
        if lowest[i] < TABLE_HEIGHT_M:
            message = f"{capsules.names[i]} reaches z = {lowest[i]:.4f} m, into the table"
            return SafetyRefusal(SafetyReason.TABLE, message)
        workspace = self.cell.safety.workspace
        for side, tool, tool_inside in zip(ARM_SIDES, tools, inside):
            if not tool_inside:
                return SafetyRefusal(
                    SafetyReason.WORKSPACE,
                    f"{side} tool at {np.round(tool, 4).tolist()} m is outside the workspace "
                    f"{workspace.minimum.tolist()} .. {workspace.maximum.tolist()} m",
                )
        i, j = np.unravel_index(int(np.argmin(clearance)), clearance.shape)
        closest = clearance[i, j]
        opening = previous_clearance is not None and closest >= previous_clearance - _CLEARANCE_TOLERANCE_M
        if closest < p.min_arm_distance_m and not opening:
            overlap = ", they overlap" if closest < 0 else ""
            closer = "" if previous_clearance is None else f", closer than the {previous_clearance:.4f} m before"
            return SafetyRefusal(
                SafetyReason.ARM_DISTANCE,
                f"{capsules.names[capsules.left[i]]} and {capsules.names[capsules.right[j]]} are "
                f"{closest:.4f} m apart (minimum {p.min_arm_distance_m:g} m{overlap}{closer})",
            )
        return None
