"""The MuJoCo twin of the two-DoFbot cell: model, cameras, grasping, tasks, scripted experts, episodes.

MuJoCo picks its OpenGL backend from MUJOCO_GL when it is first imported, so the default (EGL,
which renders on the CPU through Mesa with no display) is set here, before any module of this
package imports mujoco. `rendering.GL_BACKENDS` lists what is accepted.
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
