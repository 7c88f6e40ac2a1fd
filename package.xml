<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>pa_bicoop_ros</name>
  <version>0.1.0</version>
  <description>
    PA-BiCoop, a single-model bimanual manipulation policy with dynamic primary/auxiliary roles,
    deployed on two Yahboom DoFbot arms: inference, Pinocchio IK and Ruckig trajectories, servo-bus
    driver, rosbag2 recording, training and a MuJoCo twin of the cell.
  </description>
  <maintainer email="maintainers@pa-bicoop-ros.invalid">pa_bicoop_ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- One exec_depend per package the code imports at run time (test/packaging checks it). -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- cv2; or pip's opencv-python-headless in the venv, which then shadows it (README). -->
  <exec_depend>python3-opencv</exec_depend>
  <!-- serial: pyserial, for backend:=serial. -->
  <exec_depend>python3-serial</exec_depend>
  <!-- pa-bicoop train: the progress bar and curves.png. -->
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- No rosdep key; installed with pip into the venv (README, requirements.lock for the versions):
       pip: torch (torch; and tensorboard, which its torch.utils.tensorboard needs for the run's event files), pinocchio (pin),
       ruckig (ruckig), rosbags (rosbags), mujoco (mujoco), lz4 (lz4), backports (backports-zstd),
       smbus2 (smbus2, for backend:=i2c only), pyarrow (pyarrow) and av (av), for dataset export-lerobot only,
       pydantic (pydantic) and pydantic_core (pydantic-core), version 2, for the configuration schemas; Ubuntu's python3-pydantic is 1.x. -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
