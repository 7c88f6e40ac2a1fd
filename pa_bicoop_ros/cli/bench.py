"""`pa-bicoop bench TARGET [--json]`: benchmarks that print measured figures.

Each target lives beside the code it measures, as a `run(args) -> dict` function named in
BENCHMARKS; it is imported only when asked for, so one benchmark's heavy imports (torch, MuJoCo)
never slow another. Figures are medians / percentiles measured in one run.
"""

from __future__ import annotations

import argparse
import importlib
import json

# target -> "module:function" returning a flat dict of figures.
BENCHMARKS: dict[str, str] = {
    "bus": "pa_bicoop_ros.hardware.benchmark:bus_benchmark",
    "control": "pa_bicoop_ros.control.benchmark:run",
    "dataset": "pa_bicoop_ros.data.dataset_benchmark:dataset_benchmark",
    "model": "pa_bicoop_ros.policy_benchmark:model_benchmark",
    "node": "pa_bicoop_ros.inference.benchmark:node_benchmark",
    "record": "pa_bicoop_ros.data.benchmark:record_benchmark",
    "render": "pa_bicoop_ros.perception.benchmark:render_benchmark",
    "sim": "pa_bicoop_ros.sim.benchmark:sim_benchmark",
    "train": "pa_bicoop_ros.training.benchmark:train_benchmark",
}


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("bench", help="run a benchmark and print its figures")
    parser.add_argument("target", choices=sorted(BENCHMARKS), help="what to measure")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    parser.add_argument("--config", help="configuration name, for targets that take one")
    parser.add_argument("--duration", type=float, metavar="S", help="measurement time, for targets that take one")
    parser.add_argument("--device", help="cpu or cuda, for targets that run the network")
    parser.set_defaults(handler=run_bench)


def run_bench(args: argparse.Namespace) -> int:
    module_name, function_name = BENCHMARKS[args.target].split(":")
    figures = getattr(importlib.import_module(module_name), function_name)(args)
    if args.json:
        print(json.dumps(figures))
    else:
        width = max(len(key) for key in figures)
        for key, value in figures.items():
            print(f"{key:<{width}}  {value:.4g}" if isinstance(value, float) else f"{key:<{width}}  {value}")
    return 0
