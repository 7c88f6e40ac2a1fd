"""Loss curves as a PNG, drawn with OpenCV from the run's log (RUN/log.jsonl is the one source).

One panel: the training total loss per logged iteration (blue) and the validation loss (orange
dots joined), on a log10 loss axis (losses fall over orders of magnitude), iterations on x.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np

_SIZE = (960, 540)  # width, height in pixels
_MARGIN = (80, 30, 30, 60)  # left, top, right, bottom
_TRAIN_COLOUR = (200, 110, 30)  # BGR
_VALIDATION_COLOUR = (30, 130, 240)


def read_log(path: Path) -> list[dict]:
    if not path.exists():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def draw_loss_curves(log: list[dict], path: Path) -> None:
    """Write the curves of `log` (entries of kind train / validation) to `path` (PNG)."""
    train = [(entry["iteration"], entry["loss"]) for entry in log if entry["kind"] == "train"]
    validation = [(entry["iteration"], entry["loss"]) for entry in log if entry["kind"] == "validation"]
    width, height = _SIZE
    left, top, right, bottom = _MARGIN
    image = np.full((height, width, 3), 255, np.uint8)
    points = [(i, v) for i, v in train + validation if v > 0 and math.isfinite(v)]
    if points:
        iterations = [i for i, _ in points]
        logs = [math.log10(v) for _, v in points]
        x_range = (min(iterations), max(max(iterations), min(iterations) + 1))
        y_low, y_high = math.floor(min(logs) * 4) / 4, math.ceil(max(logs) * 4) / 4
        y_high = max(y_high, y_low + 0.25)

        def pixel(iteration: float, value: float) -> tuple[int, int]:
            x = left + (iteration - x_range[0]) / (x_range[1] - x_range[0]) * (width - left - right)
            y = top + (y_high - math.log10(value)) / (y_high - y_low) * (height - top - bottom)
            return round(x), round(y)

        for tick in np.arange(y_low, y_high + 1e-9, 0.25):
            y = pixel(x_range[0], 10**tick)[1]
            cv2.line(image, (left, y), (width - right, y), (230, 230, 230), 1)
            cv2.putText(image, f"{10**tick:.3g}", (5, y + 5), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (60, 60, 60), 1)
        for series, colour in ((train, _TRAIN_COLOUR), (validation, _VALIDATION_COLOUR)):
            drawn = [pixel(i, v) for i, v in series if v > 0 and math.isfinite(v)]
            if len(drawn) > 1:
                cv2.polylines(image, [np.array(drawn, np.int32)], False, colour, 2, cv2.LINE_AA)
            for point in drawn if colour == _VALIDATION_COLOUR else []:
                cv2.circle(image, point, 4, colour, -1, cv2.LINE_AA)
        for label, x in ((str(x_range[0]), left), (str(x_range[1]), width - right - 40)):
            cv2.putText(image, label, (x, height - bottom + 20), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (60, 60, 60), 1)
    cv2.rectangle(image, (left, top), (width - right, height - bottom), (0, 0, 0), 1)
    cv2.putText(image, "iteration", (width // 2 - 40, height - 15), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (0, 0, 0), 1)
    cv2.putText(image, "train loss", (left + 10, top + 20), cv2.FONT_HERSHEY_SIMPLEX, 0.55, _TRAIN_COLOUR, 2)
    cv2.putText(image, "validation loss", (left + 130, top + 20), cv2.FONT_HERSHEY_SIMPLEX, 0.55, _VALIDATION_COLOUR, 2)
    temporary = path.with_name(f".{path.name}.partial.png")
    if not cv2.imwrite(str(temporary), image):
        raise OSError(f"cannot write {path}")
    temporary.replace(path)
