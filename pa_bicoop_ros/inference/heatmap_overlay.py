"""The primary decoder's heatmaps as one picture for rviz: the views side by side, colour-mapped."""

from __future__ import annotations

import cv2
import numpy as np


def heatmap_overlay(heatmaps: np.ndarray, scale: int = 2) -> np.ndarray:
    """(V, S, S) per-view probabilities -> uint8 RGB (scale*S, scale*V*S, 3), each view normalised
    to its own peak so that a flat and a sharp view are both readable."""
    if heatmaps.ndim != 3:
        raise ValueError(f"heatmaps must be (views, S, S), got shape {heatmaps.shape}")
    peaks = heatmaps.reshape(len(heatmaps), -1).max(-1)[:, None, None]
    normalised = heatmaps / np.where(peaks > 0, peaks, 1.0)
    strip = np.concatenate(list(normalised), axis=1)
    gray = np.clip(strip * 255.0, 0, 255).astype(np.uint8)
    if scale > 1:
        gray = cv2.resize(gray, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
    return cv2.cvtColor(cv2.applyColorMap(gray, cv2.COLORMAP_INFERNO), cv2.COLOR_BGR2RGB)
