#!/usr/bin/env bash
# GPU measurements for the foundation solver (run through the device tool, see docs/benchmarks.md).
set -uo pipefail
export PYTHONPATH=$PWD:${TMPDIR:-/tmp}/warp_site:${PYTHONPATH:-}
export PYTHONUNBUFFERED=1
OUT=${OUT:-/tmp/out}
J=$OUT/foundation.jsonl
nvidia-smi --query-gpu=name,memory.total,driver_version,clocks.sm --format=csv | tee $OUT/gpu.txt
B="python -m pipelines.bench_speed"
echo "| run | method | device | particles | steps | s/frame | steps/s | particle-steps/s | iterations/step |"
$B sample_scenes/dam_break.toml --device cuda --frames 150 --warmup 0 --json $J --label dam24k_pcisph_150frames
$B sample_scenes/dam_break.toml --device cuda --frames 20 --warmup 2 --json $J --label dam24k_pcisph
$B sample_scenes/dam_break.toml --device cuda --frames 10 --warmup 2 --set solver.method=wcsph --json $J --label dam24k_wcsph
$B sample_scenes/dam_break.toml --device cuda --frames 5 --warmup 1 --profile --json $J --label dam24k_pcisph_profile
$B sample_scenes/dam_break.toml --device cuda --frames 2 --warmup 1 --set particles.spacing=0.00577 --set solver.method=wcsph --json $J --label dam1M_wcsph
$B sample_scenes/dam_break.toml --device cuda --frames 1 --warmup 1 --set particles.spacing=0.00577 --set solver.method=wcsph --profile --json $J --label dam1M_wcsph_profile
$B sample_scenes/dam_break.toml --device cuda --frames 3 --warmup 1 --set particles.spacing=0.00577 --json $J --label dam1M_pcisph
