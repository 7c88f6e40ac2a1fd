"""Recording, replay and datasets: rosbag2 episodes, their keyframes and xi role labels, training shards."""
