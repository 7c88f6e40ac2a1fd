"""ament_python package setup: `colcon build` on a Jazzy install, `pip install -e .` in a venv."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "pa_bicoop_ros"
SHARE = f"share/{PACKAGE}"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=[PACKAGE, f"{PACKAGE}.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (SHARE, ["package.xml"]),
        (f"{SHARE}/config", glob("config/*.yaml") + glob("config/*.xml")),
        (f"{SHARE}/config/model", glob("config/model/*.yaml")),
        (f"{SHARE}/urdf", glob("urdf/*.urdf")),
        (f"{SHARE}/launch", glob("launch/*.launch.py")),
        (f"{SHARE}/models", glob("models/*")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="pa_bicoop_ros maintainers",
    description="PA-BiCoop bimanual policy on two DoFbot arms under ROS 2 Jazzy",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "pa-bicoop = pa_bicoop_ros.cli.main:main",
            "inference_node = pa_bicoop_ros.nodes.inference_node:main",
            "trajectory_node = pa_bicoop_ros.nodes.trajectory_node:main",
            "dofbot_driver = pa_bicoop_ros.nodes.dofbot_driver:main",
            "recorder_node = pa_bicoop_ros.nodes.recorder_node:main",
            "sim_node = pa_bicoop_ros.nodes.sim_node:main",
        ],
    },
)
