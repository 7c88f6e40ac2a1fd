"""A recording for the crash test to kill: EpisodeRecorder fed images at 30 Hz and joint states at 100 Hz.

Prints `started EPISODE`, then `TOPIC STAMP_NS` for every message the recorder acknowledged,
flushed at once (a pipe keeps what was printed when the process is killed). Runs until killed.
Usage: python recording_to_kill.py OUTPUT_DIR
"""

import sys
import time

import numpy as np
from rosbags.typesys import Stores, get_typestore

from pa_bicoop_ros.data.episodes import EpisodeMetadata
from pa_bicoop_ros.data.recorder import EpisodeRecorder

RATES_HZ = {"/camera/color/image_raw": 30.0, "/joint_states": 100.0}
TYPES = {"/camera/color/image_raw": "sensor_msgs/msg/Image", "/joint_states": "sensor_msgs/msg/JointState"}


def main(output_dir: str) -> None:
    store = get_typestore(Stores.ROS2_JAZZY)
    Image, JointState = store.types["sensor_msgs/msg/Image"], store.types["sensor_msgs/msg/JointState"]
    Header, Time = store.types["std_msgs/msg/Header"], store.types["builtin_interfaces/msg/Time"]
    pixels = np.random.default_rng(0).integers(0, 255, 160 * 120 * 3, dtype=np.uint8)

    def serialise(topic: str, stamp_ns: int) -> bytes:
        header = Header(stamp=Time(sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9), frame_id="cell")
        if topic == "/joint_states":
            msg = JointState(header=header, name=["a", "b"], position=np.array([0.1, 0.2]),
                             velocity=np.zeros(0), effort=np.zeros(0))
        else:
            msg = Image(header=header, height=120, width=160, encoding="rgb8", is_bigendian=0, step=480, data=pixels)
        return bytes(store.serialize_cdr(msg, TYPES[topic]))

    recorder = EpisodeRecorder(output_dir, TYPES, compression="lz4")
    episode = recorder.start(EpisodeMetadata(task="lift_tray", instruction="lift the tray", seed=7))
    print("started", episode, flush=True)
    start = time.monotonic()
    due = {topic: start for topic in RATES_HZ}
    while True:
        topic = min(due, key=due.get)
        time.sleep(max(0.0, due[topic] - time.monotonic()))
        due[topic] += 1.0 / RATES_HZ[topic]
        stamp = time.time_ns()
        if recorder.on_message(topic, serialise(topic, stamp), stamp):
            print(topic, stamp, flush=True)


if __name__ == "__main__":
    main(sys.argv[1])
