"""Test-wide setup: any ROS process a test starts keeps DDS on this host, in a domain of its own."""

import os

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
# One domain per test run (CI sets its own); 1..101 keeps FastDDS's ports in the usual range.
os.environ.setdefault("ROS_DOMAIN_ID", str(os.getpid() % 101 + 1))
