#!/bin/bash
# The evaluation suite behind models/pa_bicoop_cpu.md's results table, end to end:
#   demonstrations (25 seeds per task through the real recorder; the first 20 successful ones train)
#   -> one dataset -> PA-BiCoop and its three ablations, one budget each (config/train/suite.yaml)
#   -> closed-loop evaluation on 25 seeds per task disjoint from the training seeds -> the table
#   -> each checkpoint's open-loop fit of its own training samples (tools/fit_report.py).
# Run from the project root after `make test` has built .venv:  tools/run_suite.sh WORK_DIR [JOBS]
# JOBS trainings (and evaluations) run at once, each with 2/JOBS torch threads (default 2 on a
# 2-core machine: one thread each). Every ROS process stays on this host, in a domain of its own.
# The tasks are every task `pa-bicoop sim tasks` lists; `tools/run_suite.sh --plan` prints the
# tasks and variants and stops. PA_BICOOP names the CLI to run (default: .venv's).
set -euo pipefail
work=${1:?usage: tools/run_suite.sh WORK_DIR [JOBS] | tools/run_suite.sh --plan}
jobs=${2:-2}
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
threads=$(( $(nproc) / jobs > 0 ? $(nproc) / jobs : 1 ))
export OMP_NUM_THREADS=$threads
cli=${PA_BICOOP:-$PWD/.venv/bin/pa-bicoop}
mapfile -t tasks < <("$cli" sim tasks)
[ "${#tasks[@]}" -gt 0 ] || { echo "run_suite: \`$cli sim tasks\` listed no task" >&2; exit 1; }
variants=(full fixed_role base_frame primary_primary)
if [ "$work" = --plan ]; then
    echo "tasks: ${tasks[*]}"
    echo "variants: ${variants[*]}"
    exit 0
fi
declare -A ablation=(
    [full]=""
    [fixed_role]="--ablation role=fixed_right"
    [base_frame]="--ablation auxiliary_frame=base"
    [primary_primary]="--ablation decoders=primary_primary --ablation auxiliary_frame=base"
)
mkdir -p "$work/demos" "$work/runs" "$work/eval"

successes() { grep -l "^success: true" "$work/demos/$1"/episode_*.yaml 2>/dev/null | wc -l; }
domain=60
for task in "${tasks[@]}"; do
    seed=0
    [ -d "$work/demos/$task" ] && seed=$(find "$work/demos/$task" -maxdepth 1 -name 'episode_*.yaml' | wc -l)
    # 25 seeds, then 5 more at a time until 20 have succeeded (at most 50 seeds)
    while [ "$seed" -lt 25 ] || { [ "$(successes "$task")" -lt 20 ] && [ "$seed" -lt 50 ]; }; do
        count=$(( seed < 25 ? 25 - seed : 5 ))
        ROS_DOMAIN_ID=$domain "$cli" sim record --task "$task" --episodes "$count" --seed "$seed" \
            --out "$work/demos/$task" --camera-width 320 --camera-height 180
        seed=$((seed + count))
    done
    domain=$((domain + 1))
done
demos=()  # the first 20 successful episodes of each task
for task in "${tasks[@]}"; do
    mapfile -t -O "${#demos[@]}" demos < <(grep -l "^success: true" "$work/demos/$task"/episode_*.yaml | head -n 20 | sed 's/\.yaml$//')
done
[ -f "$work/dataset/manifest.json" ] || "$cli" dataset build --out "$work/dataset" "${demos[@]}"

train_variant() {  # a finished or interrupted run is resumed (a finished one returns at once)
    local run=$work/runs/$1 resume=""
    [ -f "$run/checkpoints/last.pt" ] && resume=--resume
    # shellcheck disable=SC2086  # the ablation flags split into words on purpose
    "$cli" train --config suite --data "$work/dataset" --out "$run" --no-progress $resume ${ablation[$1]} \
        > "$work/runs/$1.log" 2>&1
}
eval_variant() {
    "$cli" eval --checkpoint "$work/runs/$1/checkpoints/last.pt" --episodes 25 --seed-base 100000 \
        --camera-width 320 --camera-height 180 --failure-strips "$work/eval/$1_failures" --json \
        > "$work/eval/$1.json" 2> "$work/eval/$1.log"
}
for step in train_variant eval_variant; do
    for variant in "${variants[@]}"; do
        while [ "$(jobs -rp | wc -l)" -ge "$jobs" ]; do wait -n; done
        "$step" "$variant" &
    done
    wait
done
.venv/bin/python tools/suite_table.py --dataset "$work/dataset" --runs "$work/runs" --eval "$work/eval" \
    --json "$work/results.json" > "$work/results.md"
mkdir -p "$work/fit"  # open loop, each checkpoint on its own training samples: how far off it still is
for variant in "${variants[@]}"; do
    .venv/bin/python tools/fit_report.py "$work/runs/$variant/checkpoints/last.pt" "$work/dataset" \
        --json "$work/fit/$variant.json" > "$work/fit/$variant.md"
done
cat "$work/results.md"
