"""`pa-bicoop train --config C --data DIR --out RUN [--resume] [--device cpu|cuda]`: train PA-BiCoop.

Under torchrun (`torchrun --nproc_per_node N -m pa_bicoop_ros.cli.main train ...`) every process
runs this command; training.distributed makes them one DistributedDataParallel run.
"""

from __future__ import annotations

import argparse

from pa_bicoop_ros.cell import load_cell
from pa_bicoop_ros.errors import InputError


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "train",
        help="train the policy on a keyframe dataset",
        description="Train PA-BiCoop (LAMB, warm-up + cosine schedule, SE(3) augmentation) on a dataset built "
        "by `pa-bicoop dataset build`. Writes RUN/log.jsonl, RUN/curves.png and RUN/checkpoints/{last,best}.pt.",
    )
    parser.add_argument("--config", required=True,
                        help="training config: a name under config/train (tiny, cpu, paper) or a YAML path")
    parser.add_argument("--data", required=True, metavar="DIR", help="the dataset folder")
    parser.add_argument("--out", required=True, metavar="RUN",
                        help="the run folder (new or empty, or the run to resume)")
    parser.add_argument("--resume", action="store_true", help="continue RUN from RUN/checkpoints/last.pt")
    parser.add_argument("--init", metavar="CHECKPOINT",
                        help="fine-tune: start the network from this checkpoint's weights (the same model "
                             "config and scene), with a fresh optimizer and schedule")
    parser.add_argument("--device", default="cpu", choices=("cpu", "cuda"), help="training device (default cpu)")
    parser.add_argument("--cell", help="cell file (default: the shipped config/cell.yaml)")
    parser.add_argument("--stop-after", type=int, metavar="N",
                        help="stop with a checkpoint once N iterations are done (resume later with --resume)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    parser.add_argument("--iterations", type=int, metavar="N",
                        help="train for N iterations instead of the config's (the schedule spans them)")
    parser.add_argument("--ablation", action="append", default=[], metavar="KEY=VALUE",
                        help="change one of the model's ablation switches (decoders, auxiliary_frame, role, "
                             "primary_token, auxiliary_translation), "
                        "e.g. role=fixed_left; repeatable")
    parser.set_defaults(handler=run_train)


def run_train(args: argparse.Namespace) -> int:
    # Imported here: torch is heavy and only training needs it.
    from pa_bicoop_ros.data.dataset import load_dataset
    from pa_bicoop_ros.training.config import load_training_config, with_ablation
    from pa_bicoop_ros.training.trainer import train

    if args.stop_after is not None and args.stop_after < 1:
        raise InputError(f"--stop-after must be >= 1, got {args.stop_after}")
    overrides = {}
    for item in args.ablation:
        key, separator, value = item.partition("=")
        if not separator:
            raise InputError(f"--ablation expects KEY=VALUE, got {item!r}")
        overrides[key.strip()] = value.strip()
    config = with_ablation(load_training_config(args.config), overrides)  # a bad switch is a ConfigError
    if args.iterations is not None:  # a bad count is a ConfigError too, naming the key
        config = config.changed(f"{config.source} for --iterations {args.iterations}", iterations=args.iterations)
    cell = load_cell(args.cell)
    dataset = load_dataset(args.data)
    joint_order = dataset.manifest.get("joint_order")
    if joint_order != list(cell.joint_names):
        raise InputError(f"{args.data}: built for joint order {joint_order}, cell {cell.name!r} has "
                         f"{list(cell.joint_names)}")
    if len(dataset) == 0:
        raise InputError(f"{args.data}: the dataset holds no samples")
    result = train(
        config, dataset, cell, args.out,
        cameras=tuple(dataset.manifest.get("cameras", ())),
        device=args.device, resume=args.resume, stop_after=args.stop_after,
        show_progress=not args.no_progress, data_source=str(args.data), init=args.init,
    )
    if result.rank != 0:
        return 0  # rank 0 reports for all processes
    final = f"iteration  {result.iteration}/{config.iterations}"
    if result.validation:
        figures = result.validation

        def roles(prefix: str) -> str:  # medians per arm role
            return "; ".join(
                f"{role} {figures[f'{prefix}{role}_translation_cm']:.2f} cm "
                f"{figures[f'{prefix}{role}_rotation_deg']:.1f} deg "
                f"gripper {figures[f'{prefix}{role}_gripper_accuracy']:.0%}" for role in ("primary", "auxiliary")
            )

        final += (f"\nvalidation loss {figures['loss']:.4g}, xi {figures['xi_accuracy']:.2f}; {roles('')}"
                  f"\ntraining fit {roles('fit_')}")
    print(final)
    return 0
