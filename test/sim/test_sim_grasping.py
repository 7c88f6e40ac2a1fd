"""The RLBench-style grasp: a closing gripper attaches the object between its fingers, opening releases it."""

import math

import numpy as np
import pytest

import pa_bicoop_ros.sim  # noqa: F401  (sets the MUJOCO_GL default before mujoco is imported)
import mujoco

from pa_bicoop_ros.cell import load_cell
from pa_bicoop_ros.geometry.se3 import invert, make_transform
from pa_bicoop_ros.kinematics.cell_model import CellKinematics
from pa_bicoop_ros.kinematics.ik import ArmIK
from pa_bicoop_ros.sim.grasping import Graspable
from pa_bicoop_ros.sim.simulation import CellSimulation, SceneBuilder, compile_cell_model

HALF = 0.0125
GRASP_POINT = np.array([0.13, 0.108, HALF])  # in front of the left arm, within a top-down reach


class OneCube(SceneBuilder):
    graspables = (Graspable("cube", ("cube_centre",)),)

    def add_objects(self, spec: mujoco.MjSpec) -> None:
        cube = spec.worldbody.add_body(name="cube")
        cube.add_freejoint()
        cube.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[HALF] * 3, mass=0.02)
        cube.add_site(name="cube_centre")


@pytest.fixture(scope="module")
def setup():
    cell = load_cell()
    return cell, ArmIK(CellKinematics(cell), "left"), compile_cell_model(cell, OneCube())


def _arm_at(cell, ik, position):
    """Joints putting the left tool at `position`, pointing down (tilted 10 degrees forward)."""
    tilt = math.radians(10.0)
    azimuth = math.atan2(position[1] - 0.16, position[0])
    forward = np.array([math.cos(azimuth), math.sin(azimuth), 0.0])
    approach = math.sin(tilt) * forward - math.cos(tilt) * np.array([0.0, 0.0, 1.0])
    fingers = np.array([-math.sin(azimuth), math.cos(azimuth), 0.0])
    rotation = np.column_stack([np.cross(fingers, approach), fingers, approach])
    result = ik.solve(make_transform(rotation, position), cell.home)
    assert result.success, result.reason
    return result.q


def _settle(sim, command, steps):
    sim.command(command)
    for _ in range(steps):
        sim.step()


def _start(cell, ik, model, cube_position):
    sim = CellSimulation(cell, model, OneCube.graspables)
    command = np.tile(cell.home, 2)
    command[:6] = _arm_at(cell, ik, GRASP_POINT)
    _settle(sim, command, 60)
    sim.place_body("cube", make_transform(np.eye(3), cube_position))
    _settle(sim, command, 10)
    return sim, command


def test_closing_around_the_cube_attaches_it_and_opening_releases_it(setup):
    cell, ik, model = setup
    sim, command = _start(cell, ik, model, GRASP_POINT)
    assert sim.grasping.held_by("left") is None
    command[5] = cell.upper_limits[5]
    _settle(sim, command, 40)
    assert sim.grasping.held_by("left") == "cube" and sim.grasping.holders("cube") == ("left",)
    cube_in_tool = invert(sim.tool_pose("left")) @ sim.body_pose("cube")

    command[:5] = _arm_at(cell, ik, GRASP_POINT + [0.0, 0.0, 0.02])[:5]
    _settle(sim, command, 60)
    assert sim.body_pose("cube")[2, 3] == pytest.approx(HALF + 0.02, abs=3e-3)  # lifted with the tool
    moved_in_tool = invert(sim.tool_pose("left")) @ sim.body_pose("cube")
    np.testing.assert_allclose(moved_in_tool[:3, 3], cube_in_tool[:3, 3], atol=1e-3)  # no slip in the grasp

    command[5] = cell.lower_limits[5]
    _settle(sim, command, 50)
    assert sim.grasping.held_by("left") is None
    assert sim.body_pose("cube")[2, 3] == pytest.approx(HALF, abs=2e-3)  # fell back onto the table


def test_closing_beside_the_cube_grasps_nothing(setup):
    cell, ik, model = setup
    sim, command = _start(cell, ik, model, GRASP_POINT + [0.05, 0.0, 0.0])
    command[5] = cell.upper_limits[5]
    _settle(sim, command, 40)
    assert sim.grasping.held_by("left") is None
    assert sim.grasping.closed_fraction(sim.data, "left") > 0.95  # closed on air
