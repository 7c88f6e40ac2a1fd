#!/bin/bash
# Regenerates test/data/replay/ (run from the project root after `make test` has built .venv):
# two simulator episodes recorded through the real recorder at 96x54 and 10 Hz, zstd chunks (small
# enough to ship: the handover bag is 7 MB uncompressed, 0.24 MB so), and the checkpoint fitted to them (test/data/replay/train.yaml, model.yaml) that the bag-replay
# tests run. Every ROS process stays on this host, in a domain of its own.
set -euo pipefail
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-77}
cli=.venv/bin/pa-bicoop
out=test/data/replay
work=$(mktemp -d)
record() {  # task seed
    $cli sim record --task "$1" --episodes 1 --seed "$2" --out "$work/$1" \
        --camera-width 96 --camera-height 54 --compression zstd
    grep -q "^success: true" "$work/$1/episode_0000.yaml" || { echo "$1 seed $2 failed; pick another seed" >&2; exit 1; }
}
record handover_item 2
record lift_tray 3
$cli dataset build --out "$work/dataset" "$work/handover_item" "$work/lift_tray"
$cli train --config "$out/train.yaml" --data "$work/dataset" --out "$work/run" --no-progress
for task in handover_item lift_tray; do
    rm -rf "${out:?}/$task"
    mkdir -p "$out/$task"
    cp -r "$work/$task/episode_0000" "$work/$task/episode_0000.yaml" "$out/$task/"
done
cp "$work/run/checkpoints/last.pt" "$out/fitted.pt"
du -sh "$out"
