"""`pa-bicoop bench TARGET [--json]`: benchmarks that print measured figures.

Each target lives beside the code it measures, as a function of the parsed arguments returning a
flat dict of figures; `benchmarks()` below is the one list of them. Figures are medians / percentiles
measured in one run.
"""

from __future__ import annotations

import argparse
import json
from typing import Callable

# The parser's choices, named here so that parsing imports none of what they measure.
TARGETS = ("bus", "control", "dataset", "model", "node", "record", "render", "sim", "train")


def benchmarks() -> dict[str, Callable[[argparse.Namespace], dict]]:
    """The one list of benchmarks, by target. Imported when one runs: together they bring in torch,
    MuJoCo and rclpy, 2 s that every other `pa-bicoop` command would otherwise wait for at start."""
    from pa_bicoop_ros.control.benchmark import run as control_benchmark
    from pa_bicoop_ros.data.benchmark import record_benchmark
    from pa_bicoop_ros.data.dataset_benchmark import dataset_benchmark
    from pa_bicoop_ros.hardware.benchmark import bus_benchmark
    from pa_bicoop_ros.inference.benchmark import node_benchmark
    from pa_bicoop_ros.perception.benchmark import render_benchmark
    from pa_bicoop_ros.policy_benchmark import model_benchmark
    from pa_bicoop_ros.sim.benchmark import sim_benchmark
    from pa_bicoop_ros.training.benchmark import train_benchmark

    return {
        "bus": bus_benchmark,
        "control": control_benchmark,
        "dataset": dataset_benchmark,
        "model": model_benchmark,
        "node": node_benchmark,
        "record": record_benchmark,
        "render": render_benchmark,
        "sim": sim_benchmark,
        "train": train_benchmark,
    }


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("bench", help="run a benchmark and print its figures")
    parser.add_argument("target", choices=TARGETS, help="what to measure")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    parser.add_argument("--config", help="configuration name, for targets that take one")
    parser.add_argument("--duration", type=float, metavar="S", help="measurement time, for targets that take one")
    parser.add_argument("--device", help="cpu or cuda, for targets that run the network")
    parser.set_defaults(handler=run_bench)


def run_bench(args: argparse.Namespace) -> int:
    figures = benchmarks()[args.target](args)
    if args.json:
        print(json.dumps(figures))
    else:
        width = max(len(key) for key in figures)
        for key, value in figures.items():
            print(f"{key:<{width}}  {value:.4g}" if isinstance(value, float) else f"{key:<{width}}  {value}")
    return 0
