"""The MuJoCo model of the cell, generated from the project's two-arm URDF and the cell file.

One source of truth: every link, joint, offset, limit, mass and collision shape comes from
`build_cell_urdf(cell)`, converted element by element into an `mujoco.MjSpec`; nothing about the
arm is retyped here. The simulator adds what a URDF does not describe:

* a table whose top is the cell frame's z = 0, covering the workspace footprint;
* position servos on the twelve joints (see `ServoModel` for the gains and time constant) with
  gravity compensation on the arm links, standing in for the bus servos' internal loop, which
  holds a pose against gravity with no visible droop;
* two finger bodies per gripper on slide joints, coupled to grip_joint by a joint equality
  (0 rad open, upper limit closed), so the closing fingers move as the real four-bar linkage
  does; the URDF's single grip_link flap stays in the tree for the joint state but is not drawn;
* a `tool` site on each arm's tool link (the gripping point);
* cameras from the cell's intrinsics and extrinsics, lights, shadows off for CPU rendering.

Links become bodies named like the URDF links, joints keep their URDF names, actuators are named
after the joint they drive. URDF visual geometry is drawn (group 0) and does not collide; URDF
collision geometry collides and is hidden (group 3).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass

import mujoco
import numpy as np

from pa_bicoop_ros.cell.config import ARM_JOINTS, ARM_SIDES, CameraConfig, CellConfig
from pa_bicoop_ros.geometry.rotations import euler_to_quaternion, matrix_to_quaternion
from pa_bicoop_ros.kinematics.cell_urdf import CELL_ROOT_LINK, build_cell_urdf

TIMESTEP_S = 0.002
TOOL_LINK = "tool"
GRIP_JOINT = "grip_joint"
FINGER_SIDES = ("a", "b")  # finger a on the tool's +y side, b on its -y side

TABLE_THICKNESS = 0.02
TABLE_MARGIN = 0.06  # metres of table beyond the workspace footprint on each side

VISUAL_GROUP = 0
COLLISION_GROUP = 3  # not drawn by the default visual options

# Optical frame (z forward, x right, y down) -> MuJoCo camera frame (looks along -z, y up).
_OPTICAL_TO_MUJOCO_CAMERA = np.diag([1.0, -1.0, -1.0])


@dataclass(frozen=True)
class ServoModel:
    """Position servo: torque = kp (q_cmd - q) - kv dq, clipped to the URDF's effort limit.

    The armature stands for the gear train's reflected inertia. kv is set by MuJoCo for a damping
    ratio of 1 from each joint's inertia at the home pose (about 3 % overshoot at most). Measured
    time constant (63 % of a 0.02 rad step): 20 ms at the base and wrist, 22-24 ms at the elbow
    and wrist pitch, 34 ms at the shoulder, which carries the whole arm (test_sim_model). Gravity
    compensation removes the droop a pure P servo would show (a real servo's integral action does
    the same).
    """

    kp: float = 50.0  # N m / rad
    damping_ratio: float = 1.0
    armature: float = 0.005  # kg m^2
    finger_armature: float = 0.01  # kg, on the finger slides


@dataclass(frozen=True)
class FingerGeometry:
    """The simulated fingers: the gap between their inner faces, and their box size."""

    open_gap: float = 0.070
    closed_gap: float = 0.024
    half_size: tuple[float, float, float] = (0.009, 0.004, 0.020)  # x, y (thickness), z (length)
    tip_beyond_tool: float = 0.006  # the fingertips reach this far past the tool point

    @property
    def travel(self) -> float:
        """How far each finger slides from open to closed."""
        return (self.open_gap - self.closed_gap) / 2.0


def build_cell_spec(cell: CellConfig, servo: ServoModel = ServoModel(),
                    fingers: FingerGeometry = FingerGeometry()) -> mujoco.MjSpec:
    """The cell (table, both arms, servos, fingers, cameras, lights) as an editable MjSpec.

    Tasks add their objects to the returned spec before compiling it.
    """
    spec = mujoco.MjSpec()
    spec.modelname = cell.name
    spec.compiler.degree = False  # joint ranges are the URDF's radians
    spec.option.timestep = TIMESTEP_S
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.visual.quality.shadowsize = 0
    _add_cameras_and_lights(spec, cell)
    _add_table(spec, cell)
    _add_urdf_tree(spec, ET.fromstring(build_cell_urdf(cell)))
    grip_upper = cell.joint_limits[ARM_JOINTS.index(GRIP_JOINT)].upper
    for side in ARM_SIDES:
        prefix = cell.arms[side].prefix
        spec.body(prefix + TOOL_LINK).add_site(name=prefix + TOOL_LINK, size=[0.004, 0, 0], rgba=[1, 0, 0, 0.0])
        _add_fingers(spec, prefix, fingers, grip_upper, servo)
        _add_servos(spec, prefix, servo)
    return spec


def finger_joint_name(prefix: str, finger: str) -> str:
    return f"{prefix}finger_{finger}_joint"


def element_id(model: mujoco.MjModel, kind: mujoco.mjtObj, name: str) -> int:
    """The id of a named model element; a clear error when the model has none of that name."""
    index = mujoco.mj_name2id(model, kind, name)
    if index < 0:
        raise ValueError(f"the sim model has no {kind.name.removeprefix('mjOBJ_').lower()} named {name!r}")
    return index


def _add_urdf_tree(spec: mujoco.MjSpec, robot: ET.Element) -> None:
    links = {link.get("name"): link for link in robot.findall("link")}
    children: dict[str, list[ET.Element]] = {}
    for joint in robot.findall("joint"):
        children.setdefault(joint.find("parent").get("link"), []).append(joint)
    if CELL_ROOT_LINK not in links:
        raise ValueError(f"the cell URDF has no root link {CELL_ROOT_LINK!r}")

    def add_children(parent_body: mujoco.MjsBody, parent_link: str) -> None:
        for joint in children.get(parent_link, []):
            child_link = joint.find("child").get("link")
            position, quaternion = _origin(joint.find("origin"))
            body = parent_body.add_body(name=child_link, pos=position, quat=quaternion)
            _add_joint(body, joint)
            _add_link_contents(spec, body, links[child_link], drawn=not _is_grip_link(joint))
            add_children(body, child_link)

    add_children(spec.worldbody, CELL_ROOT_LINK)


def _is_grip_link(joint: ET.Element) -> bool:
    return joint.get("name").endswith(GRIP_JOINT)


def _add_joint(body: mujoco.MjsBody, joint: ET.Element) -> None:
    kind = joint.get("type")
    if kind == "fixed":
        return
    if kind not in ("revolute", "prismatic"):
        raise ValueError(f"URDF joint {joint.get('name')}: type {kind!r} is not supported by the simulator")
    axis_element = joint.find("axis")
    axis = [float(v) for v in axis_element.get("xyz").split()] if axis_element is not None else [1.0, 0.0, 0.0]
    limit = joint.find("limit")
    body.add_joint(
        name=joint.get("name"),
        type=mujoco.mjtJoint.mjJNT_HINGE if kind == "revolute" else mujoco.mjtJoint.mjJNT_SLIDE,
        axis=axis,
        range=[float(limit.get("lower")), float(limit.get("upper"))],
        limited=mujoco.mjtLimited.mjLIMITED_TRUE,
        actfrclimited=mujoco.mjtLimited.mjLIMITED_TRUE,
        actfrcrange=[-float(limit.get("effort")), float(limit.get("effort"))],
    )


def _add_link_contents(spec: mujoco.MjSpec, body: mujoco.MjsBody, link: ET.Element, drawn: bool) -> None:
    inertial = link.find("inertial")
    if inertial is not None:
        position, quaternion = _origin(inertial.find("origin"))
        inertia = inertial.find("inertia")
        body.explicitinertial = True
        body.mass = float(inertial.find("mass").get("value"))
        body.ipos = position
        body.iquat = quaternion
        body.fullinertia = [float(inertia.get(key, 0.0)) for key in ("ixx", "iyy", "izz", "ixy", "ixz", "iyz")]
    for element in link.findall("collision"):
        geom = _add_urdf_geometry(body, element, link.get("name"))
        geom.group = COLLISION_GROUP
        geom.rgba = [0.5, 0.5, 0.5, 1.0]
    if drawn:
        for element in link.findall("visual"):
            geom = _add_urdf_geometry(body, element, link.get("name"))
            geom.group = VISUAL_GROUP
            geom.contype = 0
            geom.conaffinity = 0
            geom.density = 0.0
            geom.rgba = [0.95, 0.75, 0.15, 1.0]


def _add_urdf_geometry(body: mujoco.MjsBody, element: ET.Element, link_name: str) -> mujoco.MjsGeom:
    position, quaternion = _origin(element.find("origin"))
    shape = element.find("geometry")[0]
    if shape.tag == "cylinder":
        kind = mujoco.mjtGeom.mjGEOM_CYLINDER
        size = [float(shape.get("radius")), float(shape.get("length")) / 2.0, 0.0]
    elif shape.tag == "box":
        kind = mujoco.mjtGeom.mjGEOM_BOX
        size = [float(v) / 2.0 for v in shape.get("size").split()]
    elif shape.tag == "sphere":
        kind = mujoco.mjtGeom.mjGEOM_SPHERE
        size = [float(shape.get("radius")), 0.0, 0.0]
    else:
        raise ValueError(f"URDF link {link_name}: geometry <{shape.tag}> is not supported by the simulator")
    return body.add_geom(type=kind, size=size, pos=position, quat=quaternion)


def _origin(origin: ET.Element | None) -> tuple[list[float], list[float]]:
    """URDF origin -> MuJoCo (pos, quat w x y z). URDF rpy is the project's extrinsic xyz Euler."""
    if origin is None:
        return [0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]
    position = [float(v) for v in origin.get("xyz", "0 0 0").split()]
    rpy = np.array([float(v) for v in origin.get("rpy", "0 0 0").split()])
    return position, mujoco_quaternion(euler_to_quaternion(np.degrees(rpy)))


def mujoco_quaternion(quaternion_xyzw: np.ndarray) -> list[float]:
    """The project's x y z w quaternion in MuJoCo's w x y z order."""
    x, y, z, w = (float(v) for v in quaternion_xyzw)
    return [w, x, y, z]


def _add_servos(spec: mujoco.MjSpec, prefix: str, servo: ServoModel) -> None:
    for name in ARM_JOINTS:
        joint = spec.joint(prefix + name)
        joint.armature = servo.armature
        joint.actgravcomp = True  # the compensation is part of the servo's effort, within its limit
        actuator = spec.add_actuator(name=prefix + name, target=prefix + name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        actuator.set_to_position(kp=servo.kp, dampratio=servo.damping_ratio)
        actuator.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        actuator.ctrlrange = joint.range
    # Everything that moves hangs on the first arm joint: compensate all of it, fingers included.
    first = spec.joint(prefix + ARM_JOINTS[0]).parent
    for body in [first, *first.find_all(mujoco.mjtObj.mjOBJ_BODY)]:
        body.gravcomp = 1.0


def _add_fingers(spec: mujoco.MjSpec, prefix: str, fingers: FingerGeometry, grip_upper: float,
                 servo: ServoModel) -> None:
    tool = spec.body(prefix + TOOL_LINK)
    hx, hy, hz = fingers.half_size
    centre_z = fingers.tip_beyond_tool - hz
    for finger, sign in zip(FINGER_SIDES, (1.0, -1.0)):
        body = tool.add_body(name=f"{prefix}finger_{finger}", pos=[0.0, sign * (fingers.open_gap / 2.0 + hy), centre_z])
        joint = body.add_joint(
            name=finger_joint_name(prefix, finger),
            type=mujoco.mjtJoint.mjJNT_SLIDE,
            axis=[0.0, -sign, 0.0],  # inwards
            range=[0.0, fingers.travel],
            limited=mujoco.mjtLimited.mjLIMITED_TRUE,
            armature=servo.finger_armature,
        )
        body.add_geom(
            name=f"{prefix}finger_{finger}",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[hx, hy, hz],
            mass=0.005,
            rgba=[0.2, 0.2, 0.2, 1.0],
            friction=[1.5, 0.005, 0.0001],
        )
        coupling = spec.add_equality(
            name=f"{prefix}finger_{finger}_coupling",
            type=mujoco.mjtEq.mjEQ_JOINT,
            objtype=mujoco.mjtObj.mjOBJ_JOINT,
            name1=joint.name,
            name2=prefix + GRIP_JOINT,
        )
        # finger slide = (travel / grip upper limit) * grip angle: open at 0, closed at the limit.
        coupling.data = np.array([0.0, fingers.travel / grip_upper] + [0.0] * 10)


def _add_table(spec: mujoco.MjSpec, cell: CellConfig) -> None:
    low, high = cell.workspace.minimum, cell.workspace.maximum
    centre = (low[:2] + high[:2]) / 2.0
    half = (high[:2] - low[:2]) / 2.0 + TABLE_MARGIN
    spec.worldbody.add_geom(
        name="table",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[half[0], half[1], TABLE_THICKNESS / 2.0],
        pos=[centre[0], centre[1], -TABLE_THICKNESS / 2.0],
        rgba=[0.55, 0.42, 0.30, 1.0],
        friction=[0.8, 0.005, 0.0001],
    )


def _add_cameras_and_lights(spec: mujoco.MjSpec, cell: CellConfig) -> None:
    spec.worldbody.add_light(name="key", pos=[0.3, 0.0, 1.5], dir=[0.0, 0.0, -1.0], castshadow=False,
                             diffuse=[0.6, 0.6, 0.6])
    spec.worldbody.add_light(name="fill", pos=[1.0, 0.6, 1.0], dir=[-0.6, -0.4, -0.7], castshadow=False,
                             diffuse=[0.35, 0.35, 0.35])
    spec.visual.headlight.ambient = [0.25, 0.25, 0.25]
    # One near / far plane for every camera: the renderer clips each camera's own range itself.
    near = min(camera.depth_range[0] for camera in cell.cameras.values())
    far = max(camera.depth_range[1] for camera in cell.cameras.values())
    spec.stat.extent = 1.0  # znear and zfar are fractions of the extent: make them metres
    spec.visual.map.znear = near
    spec.visual.map.zfar = far * 1.5  # beyond the largest depth range, so range ends are never clipped by GL
    spec.visual.global_.offwidth = max(camera.intrinsics.width for camera in cell.cameras.values())
    spec.visual.global_.offheight = max(camera.intrinsics.height for camera in cell.cameras.values())
    for camera in cell.cameras.values():
        _add_camera(spec, camera)


def _add_camera(spec: mujoco.MjSpec, camera: CameraConfig) -> None:
    """A pinhole camera exactly as the cell file describes it (focal lengths, principal point, pose).

    MuJoCo's intrinsic camera model takes the sensor size and focal length in length units; with
    a sensor of width x height "pixels" of unit size they are the pixel values. Its principal
    point is an offset from the sensor centre, measured (by rendering markers at known points:
    test_sim_rendering) to move the image by minus the offset on both axes; the centre is
    (W - 1) / 2, (H - 1) / 2 in the project's convention of pixel centres at integers.
    """
    k = camera.intrinsics
    rotation = camera.pose_in_cell[:3, :3] @ _OPTICAL_TO_MUJOCO_CAMERA
    spec.worldbody.add_camera(
        name=camera.name,
        pos=camera.pose_in_cell[:3, 3].tolist(),
        quat=mujoco_quaternion(matrix_to_quaternion(rotation)),
        resolution=[k.width, k.height],
        sensor_size=[float(k.width), float(k.height)],
        focal_pixel=[k.fx, k.fy],
        principal_pixel=[(k.width - 1) / 2.0 - k.cx, (k.height - 1) / 2.0 - k.cy],
    )
