"""Calibrating a real cell: the camera's pose from a ChArUco board, a depth cross-check, the overlay check."""
