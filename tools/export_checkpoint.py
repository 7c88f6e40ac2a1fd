"""A run's checkpoint as a file to ship: the weights, configuration and provenance, no training state.

A run's checkpoints/last.pt carries the optimizer state to resume from (about two thirds of the
file); inference never reads it. This writes the rest to a new file, checked on the way, and
prints what the copy says it was trained on.

    .venv/bin/python tools/export_checkpoint.py RUN/checkpoints/last.pt models/pa_bicoop_cpu.pt
"""

from __future__ import annotations

import argparse
from pathlib import Path

from pa_bicoop_ros.model.checkpoint import save_deployable_copy


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("source", type=Path, help="a checkpoint, e.g. RUN/checkpoints/last.pt")
    parser.add_argument("destination", type=Path, help="the file to write (replaced atomically)")
    args = parser.parse_args()
    copy = save_deployable_copy(args.source, args.destination)
    seeds = copy.provenance.get("episode_seeds", {})
    print(f"{args.destination}: {args.destination.stat().st_size / 1e6:.1f} MB "
          f"(from {args.source.stat().st_size / 1e6:.1f} MB), model {copy.config.name!r}, "
          f"{sum(len(values) for values in seeds.values())} training episodes over {len(seeds)} tasks, "
          f"{len(copy.trained_instructions or ())} instructions")


if __name__ == "__main__":
    main()
