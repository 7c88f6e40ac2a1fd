"""Training curves as a PNG, drawn with matplotlib from the run's log (RUN/log.jsonl is the one source).

Top panel: the training total loss per logged iteration (blue) and the validation loss (orange
dots joined). Bottom panel, once validations (or, without validation episodes, fit checks) have
run: the open-loop median translation errors per arm role in cm, on the validation episodes
(thick) and on the fit subset of training samples (thin): whether the policy is learning to place
the arms, not only to lower its loss. Both on log10 axes (they fall over orders of magnitude),
iterations on x.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

# The Figure and its Agg canvas directly, not pyplot: no display, no backend or global figure state.
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter

_WIDTH_PX = 960
_PANEL_HEIGHT_PX = 420
_DPI = 100
_MARGINS_PX = (80, 15, 20, 50)  # left, top, right, bottom, of each panel (fixed: cheaper than tight_layout)
_TRAIN_COLOUR = "#1e6ec8"
_VALIDATION_COLOUR = "#f0821e"
_ROLE_COLOURS = {"primary": "#289628", "auxiliary": "#a028a0"}


def read_log(path: Path) -> list[dict]:
    if not path.exists():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def draw_loss_curves(log: list[dict], path: Path) -> None:
    """Write the curves of `log` (entries of kind train / validation / fit) to `path` (PNG)."""
    validations = [entry for entry in log if entry["kind"] == "validation"]
    evaluations = [entry for entry in log if entry["kind"] in ("validation", "fit")]  # fit: no held-out episodes
    loss_series = [
        ("train loss", _TRAIN_COLOUR, 2, False, [(e["iteration"], e["loss"]) for e in log if e["kind"] == "train"]),
        ("validation loss", _VALIDATION_COLOUR, 2, True, [(e["iteration"], e["loss"]) for e in validations]),
    ]
    error_series = []
    for role, colour in _ROLE_COLOURS.items():
        for prefix, label, width in (("", "validation", 2), ("fit_", "training fit", 1)):
            key = f"{prefix}{role}_translation_cm"
            points = [(e["iteration"], e[key]) for e in evaluations if key in e]
            if points:
                error_series.append((f"{role} cm, {label}", colour, width, True, points))
    panels = [("loss", loss_series)] + ([("translation error (cm)", error_series)] if error_series else [])
    height = _PANEL_HEIGHT_PX * len(panels)
    figure = Figure(figsize=(_WIDTH_PX / _DPI, height / _DPI), dpi=_DPI)
    FigureCanvasAgg(figure)
    left, top, right, bottom = _MARGINS_PX
    figure.subplots_adjust(left=left / _WIDTH_PX, right=1 - right / _WIDTH_PX, top=1 - top / height,
                           bottom=bottom / height, hspace=(top + bottom) / (_PANEL_HEIGHT_PX - top - bottom))
    for axes, (ylabel, series) in zip(figure.subplots(len(panels), 1, squeeze=False)[:, 0], panels):
        _draw_panel(axes, ylabel, series)
    temporary = path.with_name(f".{path.name}.partial.png")
    figure.savefig(temporary, format="png")
    temporary.replace(path)


def _draw_panel(axes, ylabel: str, series: list) -> None:
    """series: (label, colour, line width, dots at the points, [(iteration, value)])."""
    drawn = False
    for label, colour, width, dots, values in series:
        points = [(i, v) for i, v in values if v > 0 and math.isfinite(v)]  # a log axis shows only these
        if points:
            iterations, ys = zip(*points)
            axes.plot(iterations, ys, color=colour, linewidth=width, marker="o" if dots else None,
                      markersize=2 + 2 * width, label=label)
            drawn = True
    if drawn:
        axes.set_yscale("log")
        plain = FuncFormatter(lambda value, _: f"{value:.3g}")  # 0.3, not 3 x 10^-1
        axes.yaxis.set_major_formatter(plain)
        axes.yaxis.set_minor_formatter(plain)
        axes.legend(loc="upper right", fontsize="small")
    axes.grid(True, which="major", color="#e6e6e6")
    axes.set_xlabel("iteration")
    axes.set_ylabel(ylabel)
