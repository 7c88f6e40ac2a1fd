"""The rclpy node shells: parameters, topics, QoS and timers around the plain-Python cores."""
