#!/usr/bin/env bash
# GPU: the paper's method vs the conventional solver (Table 1) at the paper's counts, then at 10x.
#   bash pipelines/device_runs/method.sh          # everything
#   bash pipelines/device_runs/method.sh short    # Table 1 at the paper's counts and a profile only (tight lease)
set -uo pipefail
export PYTHONPATH=$PWD:${TMPDIR:-/tmp}/warp_site:${PYTHONPATH:-}
export PYTHONUNBUFFERED=1
OUT=${OUT:-/tmp/out}
J=$OUT/method.jsonl
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv | tee $OUT/gpu.txt
OFF="--set turbulence.hermite=false --set turbulence.large.k=0 --set turbulence.normal.k=0 --set turbulence.small.k=0"
b() { timeout 170 python -m pipelines.bench_speed "$@" --device cuda --json $J; }
echo "| run | method | device | particles | steps | s/frame | steps/s | particle-steps/s | iterations/step |"
# Table 1 at the paper's counts: frames 1..150 timed after one warm-up frame
b sample_scenes/dam_break.toml --frames 149 --warmup 1 $OFF --label table1_dam24k_conventional
b sample_scenes/dam_break.toml --frames 149 --warmup 1 --label table1_dam24k_method
b sample_scenes/stream.toml --frames 149 --warmup 1 $OFF --label table1_stream45k_conventional
b sample_scenes/stream.toml --frames 149 --warmup 1 --label table1_stream45k_method
b sample_scenes/dam_break.toml --frames 3 --warmup 1 --profile --label dam24k_method_profile
[ "${1:-}" = "short" ] && exit 0
# 10x the paper's counts
b sample_scenes/dam_break.toml --frames 20 --warmup 1 --set particles.spacing=0.00928 $OFF --label dam240k_conventional
b sample_scenes/dam_break.toml --frames 20 --warmup 1 --set particles.spacing=0.00928 --label dam240k_method
b sample_scenes/stream.toml --frames 149 --warmup 1 --set particles.spacing=0.0058 $OFF --label stream450k_conventional
b sample_scenes/stream.toml --frames 149 --warmup 1 --set particles.spacing=0.0058 --label stream450k_method
