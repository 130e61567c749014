#!/usr/bin/env bash
# GPU measurements of the paper's method against the conventional solver (Table 1 style), and the 1M runs.
set -uo pipefail
export PYTHONPATH=$PWD:${TMPDIR:-/tmp}/warp_site:${PYTHONPATH:-}
export PYTHONUNBUFFERED=1
OUT=${OUT:-/tmp/out}
J=$OUT/method.jsonl
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv | tee $OUT/gpu.txt
B="python -m pipelines.bench_speed sample_scenes/dam_break.toml --device cuda --json $J"
OFF="--set turbulence.hermite=false --set turbulence.large.k=0 --set turbulence.normal.k=0 --set turbulence.small.k=0"
FINE="--set particles.spacing=0.00577"
echo "| run | method | device | particles | steps | s/frame | steps/s | particle-steps/s | iterations/step |"
$B --frames 50 --warmup 2 $OFF --label dam24k_pcisph_conventional
$B --frames 50 --warmup 2 --label dam24k_pcisph_method
$B --frames 10 --warmup 2 --set solver.method=wcsph $OFF --label dam24k_wcsph_conventional
$B --frames 10 --warmup 2 --set solver.method=wcsph --label dam24k_wcsph_method
$B --frames 3 --warmup 1 --profile --label dam24k_pcisph_method_profile
$B --frames 148 --warmup 2 --label dam24k_pcisph_method_to_frame150
$B --frames 2 --warmup 1 $FINE $OFF --label dam1M_pcisph_conventional
$B --frames 2 --warmup 1 $FINE --label dam1M_pcisph_method
$B --frames 1 --warmup 1 $FINE --profile --label dam1M_pcisph_method_profile
