"""Training curves as a PNG, drawn with OpenCV from the run's log (RUN/log.jsonl is the one source).

Top panel: the training total loss per logged iteration (blue) and the validation loss (orange
dots joined). Bottom panel, once validations (or, without validation episodes, fit checks) have
run: the open-loop median translation errors per arm role in cm, on the validation episodes
(thick) and on the fit subset of training samples (thin): whether the policy is learning to place the arms, not only to lower its loss. Both on
log10 axes (they fall over orders of magnitude), iterations on x.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np

_WIDTH = 960
_PANEL_HEIGHT = 420
_MARGIN = (80, 30, 30, 50)  # left, top, right, bottom, of each panel
_TRAIN_COLOUR = (200, 110, 30)  # BGR
_VALIDATION_COLOUR = (30, 130, 240)
_ROLE_COLOURS = {"primary": (40, 150, 40), "auxiliary": (160, 40, 160)}
_TEXT = (60, 60, 60)


def read_log(path: Path) -> list[dict]:
    if not path.exists():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def draw_loss_curves(log: list[dict], path: Path) -> None:
    """Write the curves of `log` (entries of kind train / validation) to `path` (PNG)."""
    validations = [entry for entry in log if entry["kind"] == "validation"]
    evaluations = [entry for entry in log if entry["kind"] in ("validation", "fit")]  # fit: no held-out episodes
    loss_series = [
        ("train loss", _TRAIN_COLOUR, 2, False, [(e["iteration"], e["loss"]) for e in log if e["kind"] == "train"]),
        ("validation loss", _VALIDATION_COLOUR, 2, True, [(e["iteration"], e["loss"]) for e in validations]),
    ]
    error_series = []
    for role, colour in _ROLE_COLOURS.items():
        for prefix, label, thickness in (("", "validation", 2), ("fit_", "training fit", 1)):
            key = f"{prefix}{role}_translation_cm"
            points = [(e["iteration"], e[key]) for e in evaluations if key in e]
            if points:
                error_series.append((f"{role} cm, {label}", colour, thickness, True, points))
    panels = [loss_series] + ([error_series] if error_series else [])
    image = np.full((_PANEL_HEIGHT * len(panels), _WIDTH, 3), 255, np.uint8)
    for number, series in enumerate(panels):
        _draw_panel(image[number * _PANEL_HEIGHT : (number + 1) * _PANEL_HEIGHT], series)
    temporary = path.with_name(f".{path.name}.partial.png")
    if not cv2.imwrite(str(temporary), image):
        raise OSError(f"cannot write {path}")
    temporary.replace(path)


def _draw_panel(image: np.ndarray, series: list) -> None:
    """series: (label, BGR colour, line thickness, dots at the points, [(iteration, value)])."""
    height, width = image.shape[:2]
    left, top, right, bottom = _MARGIN
    points = [(i, v) for *_, values in series for i, v in values if v > 0 and math.isfinite(v)]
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
            cv2.putText(image, f"{10**tick:.3g}", (5, y + 5), cv2.FONT_HERSHEY_SIMPLEX, 0.45, _TEXT, 1)
        for _, colour, thickness, dots, values in series:
            drawn = [pixel(i, v) for i, v in values if v > 0 and math.isfinite(v)]
            if len(drawn) > 1:
                cv2.polylines(image, [np.array(drawn, np.int32)], False, colour, thickness, cv2.LINE_AA)
            for point in drawn if dots else []:
                cv2.circle(image, point, 2 + thickness, colour, -1, cv2.LINE_AA)
        for label, x in ((str(x_range[0]), left), (str(x_range[1]), width - right - 40)):
            cv2.putText(image, label, (x, height - bottom + 20), cv2.FONT_HERSHEY_SIMPLEX, 0.45, _TEXT, 1)
    cv2.rectangle(image, (left, top), (width - right, height - bottom), (0, 0, 0), 1)
    cv2.putText(image, "iteration", (width // 2 - 40, height - 12), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (0, 0, 0), 1)
    x = left + 10
    for label, colour, *_ in series:
        cv2.putText(image, label, (x, top + 20), cv2.FONT_HERSHEY_SIMPLEX, 0.5, colour, 2)
        x += 12 + cv2.getTextSize(label, cv2.FONT_HERSHEY_SIMPLEX, 0.5, 2)[0][0]
