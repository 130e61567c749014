#!/usr/bin/env bash
# The short version of method.sh for a tight lease: Table 1 at the paper's counts and a profile.
set -uo pipefail
export PYTHONPATH=$PWD:${TMPDIR:-/tmp}/warp_site:${PYTHONPATH:-}
export PYTHONUNBUFFERED=1
OUT=${OUT:-/tmp/out}
J=$OUT/method.jsonl
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv | tee $OUT/gpu.txt
OFF="--set turbulence.hermite=false --set turbulence.large.k=0 --set turbulence.normal.k=0 --set turbulence.small.k=0"
b() { timeout 100 python -m pipelines.bench_speed "$@" --device cuda --json $J; }
echo "| run | method | device | particles | steps | s/frame | steps/s | particle-steps/s | iterations/step |"
b sample_scenes/dam_break.toml --frames 149 --warmup 1 $OFF --label table1_dam24k_conventional
b sample_scenes/dam_break.toml --frames 149 --warmup 1 --label table1_dam24k_method
b sample_scenes/stream.toml --frames 149 --warmup 1 $OFF --label table1_stream45k_conventional
b sample_scenes/stream.toml --frames 149 --warmup 1 --label table1_stream45k_method
b sample_scenes/dam_break.toml --frames 3 --warmup 1 --profile --label dam24k_method_profile
