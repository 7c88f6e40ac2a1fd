"""Kinematics of the cell: the two-arm URDF and its Pinocchio model."""
