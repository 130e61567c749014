#!/usr/bin/env bash
# GPU runs for issues 3-8, one mode per device call (each well inside the 600 s call limit):
#   bash pipelines/device_runs/paper.sh scenes   # CUDA known-answer tests; the paper's scenes via `turbsph run` (Table 1, figure
#                                                # frames); Table 1 at 10x the paper's counts
#   bash pipelines/device_runs/paper.sh sweep    # `turbsph bench speed` 24k..4M, graph and host loop, per-pass profile; largest scene
#   bash pipelines/device_runs/paper.sh long     # 100,000-step long runs (dam break, stream; method and conventional)
#   SIZES=24k,1M,4M LONG_WALL=240 bash pipelines/device_runs/paper.sh rest   # sweep, then long runs, in one call
#   bash pipelines/device_runs/paper.sh s3b      # CUDA tests, Table 1 dam pair, 10x dam pair + sorting before/after, sweep, graph
#   bash pipelines/device_runs/paper.sh s4       # session 4: the cell grid before/after (old tree from .gpu/old_tree.tar.gz, same
#                                                # card, same call), sweep 24k..4M, plain WCSPH 1M, 10x dam conventional
#   bash pipelines/device_runs/paper.sh s4b      # whole dam-break runs on step graphs; the 10x dam unsorted; Table 1's stream pair
#   bash pipelines/device_runs/paper.sh s5a      # session 5 before/after in one call: old tree, reductions + slot-major lists
#                                                # (mid tree), + fused method walks (this tree); 24k and 1M profiled, WCSPH 1M
#   bash pipelines/device_runs/paper.sh s5b      # = s4b on the session-5 tree (step graphs over whole runs, sorting, stream pair)
#   bash pipelines/device_runs/paper.sh s5c      # 24k-4M profiled, then the largest dam break with the method (direct probe)
#   bash pipelines/device_runs/paper.sh s5d      # the sweep 24k-4M, the previous tree at 24k/1M (no VTK needed)
#   bash pipelines/device_runs/paper.sh s5e      # CUDA tests, Table 1's dam pair (needs VTK)
#   bash pipelines/device_runs/paper.sh s5f      # this tree against .gpu/mid_tree.tar.gz; frame phases (no VTK needed)
#   bash pipelines/device_runs/paper.sh s5g      # threads per block 256 / 64 / 128 (no VTK needed)
#   LARGEST=55000000 bash pipelines/device_runs/paper.sh largest   # the direct capacity probe
#   LONG_TWO=1 LONG_WALL=540 ... long            # only the method's dam break and stream
# Needs warp (.gpu/warp_device.sh) and the minimal VTK (.gpu/vtk_min.tar.xz: vtkCommonCore/DataModel/IOXML of the
# vtk 9.7.2 cp312 wheel, the modules the frame writer imports). Results land in $OUT (8 files at most).
set -uo pipefail
export PYTHONUNBUFFERED=1
T=${TMPDIR:-/tmp}
if [ -f .gpu/vtk_min.tar.xz ] && [ ! -d "$T/vtk_site/vtkmodules" ]; then mkdir -p "$T/vtk_site" && tar -xJf .gpu/vtk_min.tar.xz -C "$T/vtk_site"; fi
export PYTHONPATH=$PWD:$T/vtk_site:$T/warp_site:${PYTHONPATH:-}
OUT=${OUT:-/tmp/out}
R=$T/turbsph_runs
mkdir -p "$R" "$OUT"
MODE=$1
nvidia-smi --query-gpu=name,memory.total,driver_version,clocks.max.sm --format=csv | tee "$R/gpu_$MODE.txt" "$OUT/gpu_$MODE.txt"
python -c "import warp; print('warp', warp.config.version)" || exit 3
python -c "import vtkmodules.vtkIOXML" 2>/dev/null && echo "vtk ok" || echo "no VTK here: modes that write frames will fail"
# the conventional twin: solver.scene.CONVENTIONAL_OVERRIDES as --set arguments
OFF=$(python -c "from solver.scene import CONVENTIONAL_OVERRIDES as c; print(' '.join('--set ' + o for o in c))")
run() {  # run NAME LIMIT_S ARGS...: `turbsph run` on cuda into $R/NAME
  local name=$1 lim=$2; shift 2
  local t0=$SECONDS
  timeout "$lim" python -m pipelines.cli run "$@" --device cuda --out "$R/$name" --overwrite --quiet --checkpoint-every 0 > "$R/$name.log" 2>&1
  echo "run $name: rc=$? $((SECONDS - t0)) s; $(tail -c 300 "$R/$name.log" | tr '\n' ' ')" | tee -a "$R/summary_$MODE.txt"
}
b() {  # b LIMIT_S SCENE ARGS...: whole frames, no output (python -m pipelines.bench_speed), one JSON line into $J
  timeout "$1" python -m pipelines.bench_speed "${@:2}" --device cuda --json "$J" 2>&1 | grep -v '^Module' | tail -1
}
sw() {  # sw LIMIT NAME ARGS...: `turbsph bench speed` on cuda (in the current tree) into $OUT/NAME.json/.md (later --loops wins)
  local lim=$1 name=$2; shift 2
  timeout "$lim" python -m pipelines.cli bench speed --device cuda --loops host "$@" --json "$OUT/$name.json" --markdown "$OUT/$name.md" \
    2>&1 | grep -v '^Module' | grep -E '^(conventional|method) ' ; echo "$name done"
}
largest_fit() {  # largest_fit SWEEP_JSON: the dam break that 85 % of min(card, 80 GB) holds at the largest method row's B/particle
  python - "$1" <<'PY' 2>/dev/null | tail -1
import json, sys
import warp as wp
rows = [r for r in json.load(open(sys.argv[1])) if r.get("variant") == "method" and "bytes_per_particle" in r]
r = max(rows, key=lambda r: r["fluid_particles"])
wp.config.quiet = True
wp.init()
print(int(0.85 * min(wp.get_device("cuda").total_memory, 80e9) / r["bytes_per_particle"]))
PY
}
pick() {  # pick NAME FRAMES...: the run's records and the named frames, as a file list relative to $R
  local name=$1; shift
  (cd "$R" && ls "$name"/*.json "$name"/*.csv "$name"/*.vtp 2>/dev/null
   for f in "$@"; do ls "$name"/*_$(printf %06d "$f").vtu 2>/dev/null; done)
}
case "$MODE" in
scenes)
  TURBSPH_TEST_DEVICE=cuda timeout 240 python -m pytest -q -x -p no:cacheprovider tests/test_turbulence.py tests/test_poisson_disk.py \
    tests/test_kernels_neighbors.py tests/test_graph.py > "$R/cuda_tests.log" 2>&1; echo "cuda tests rc=$?"; tail -3 "$R/cuda_tests.log"
  run warmup 120 sample_scenes/stream.toml --frames 2 --set turbulence.kernel_output=true   # compiles every module once
  run stream_method 200 sample_scenes/stream.toml --set turbulence.kernel_output=true
  run stream_conventional 150 sample_scenes/stream.toml $OFF
  run dam_break_method 150 sample_scenes/dam_break.toml
  run dam_break_conventional 120 sample_scenes/dam_break.toml $OFF
  for n in stream_method stream_conventional dam_break_method dam_break_conventional; do tail -2 "$R/$n/timings.csv" 2>/dev/null; done
  # Table 1 at 10x the paper's counts (whole runs, no output: python -m pipelines.bench_speed)
  J=$R/table1_10x.jsonl
  b 70 sample_scenes/dam_break.toml --frames 149 --warmup 1 --set particles.spacing=0.00928 $OFF --label dam240k_conventional
  b 90 sample_scenes/dam_break.toml --frames 149 --warmup 1 --set particles.spacing=0.00928 --label dam240k_method
  b 90 sample_scenes/stream.toml --frames 149 --warmup 1 --set particles.spacing=0.0058 $OFF --label stream450k_conventional
  b 110 sample_scenes/stream.toml --frames 149 --warmup 1 --set particles.spacing=0.0058 --label stream450k_method
  (cd "$R" && { pick stream_method 50 77 87 100 103 117 147 150 177; } \
      | tar -cf - -T - | split -b 15M - "$OUT/stream_method.tar.")
  (cd "$R" && pick stream_conventional 50 100 150 | tar -cf "$OUT/stream_conventional.tar" -T -)
  (cd "$R" && { pick dam_break_method 50 100 150; pick dam_break_conventional 50 100 150; } | tar -cf "$OUT/dam_break.tar" -T -)
  (cd "$R" && tar -czf "$OUT/logs_scenes.tgz" *.log *.txt *.jsonl */run.json */timings.csv */*.pvd) ;;
verify)  # the graph driver on CUDA, the dam break's Table 1 row, a short sweep, the 10x dam break (a tight lease)
  TURBSPH_TEST_DEVICE=cuda timeout 90 python -m pytest -q -x -p no:cacheprovider tests/test_graph.py tests/test_turbulence.py \
    > "$R/cuda_tests.log" 2>&1; echo "cuda tests rc=$?"; tail -3 "$R/cuda_tests.log"; cp "$R/cuda_tests.log" "$OUT/"
  run dam_break_method 60 sample_scenes/dam_break.toml
  run dam_break_conventional 40 sample_scenes/dam_break.toml $OFF
  for n in dam_break_method dam_break_conventional; do tail -2 "$R/$n/timings.csv" 2>/dev/null; grep -o '"step_loop": "[^"]*"' "$R/$n/run.json"; done
  (cd "$R" && { pick dam_break_method 50 100 150; pick dam_break_conventional 50 100 150; ls *.log; } | tar -czf "$OUT/dam_break.tgz" -T -)
  timeout 130 python -m pipelines.cli bench speed --device cuda --sizes 24k,1M --loops graph,host --profile --min-seconds 1 \
    --json "$OUT/speed_sweep.json" --markdown "$OUT/speed_sweep.md" 2>&1 | grep -v '^Module' | tail -30
  J=$OUT/table1_10x.jsonl
  b 50 sample_scenes/dam_break.toml --frames 149 --warmup 1 --set particles.spacing=0.00928 $OFF --label dam240k_conventional
  b 70 sample_scenes/dam_break.toml --frames 149 --warmup 1 --set particles.spacing=0.00928 --label dam240k_method ;;
s3b)  # session 3, one call, most needed first (each part leaves its files in $OUT at once): CUDA tests of the new
  # paths; Table 1's dam break pair (paper's count, `turbsph run`, host loop); the 10x dam break pair with cell sorting
  # and the method without it (sorting before/after, same card, same call); the sweep 24k..4M; the step graph at 24k
  TURBSPH_TEST_DEVICE=cuda timeout 45 python -m pytest -q -x -p no:cacheprovider tests/test_reorder_snapshot.py \
    > "$OUT/cuda_tests.log" 2>&1; echo "cuda tests rc=$?"; tail -2 "$OUT/cuda_tests.log"
  run dam_break_method 60 sample_scenes/dam_break.toml
  run dam_break_conventional 45 sample_scenes/dam_break.toml $OFF
  for n in dam_break_method dam_break_conventional; do tail -1 "$R/$n/timings.csv" 2>/dev/null; done
  (cd "$R" && { pick dam_break_method 50 100 150; pick dam_break_conventional 50 100 150; ls *.log; } | tar -czf "$OUT/dam_break.tgz" -T -)
  J=$OUT/table1_10x.jsonl
  b 50 sample_scenes/dam_break.toml --frames 149 --warmup 1 --set particles.spacing=0.00928 $OFF --label dam240k_conventional_sort1
  b 80 sample_scenes/dam_break.toml --frames 149 --warmup 1 --set particles.spacing=0.00928 --label dam240k_method_sort1
  b 60 sample_scenes/dam_break.toml --frames 149 --warmup 1 --set particles.spacing=0.00928 --set solver.sort_every=0 --label dam240k_method_sort0
  b 50 sample_scenes/dam_break.toml --frames 149 --warmup 1 --set particles.spacing=0.00928 --label dam240k_method_sort1
  timeout 200 python -m pipelines.cli bench speed --device cuda --sizes 24k,250k,1M,4M --loops host --profile --min-seconds 0.8 \
    --json "$OUT/speed_sweep.json" --markdown "$OUT/speed_sweep.md" 2>&1 | grep -v '^Module' | tail -30
  timeout 45 python -m pipelines.cli bench speed --device cuda --sizes 24k --loops graph,host --min-seconds 0.5 \
    --json "$OUT/speed_24k_graph_host.json" --markdown "$OUT/speed_24k_graph_host.md" 2>&1 | grep -v '^Module' | tail -6 ;;
s4)  # session 4, most needed first, each part's files in $OUT as it ends
  TURBSPH_TEST_DEVICE=cuda timeout 60 python -m pytest -q -x -p no:cacheprovider tests/test_kernels_neighbors.py tests/test_reorder_snapshot.py \
    > "$OUT/cuda_tests.log" 2>&1; echo "cuda tests rc=$?"; tail -2 "$OUT/cuda_tests.log"
  sw 190 speed_sweep --sizes 24k,250k,1M,4M --profile --min-seconds 0.8
  OLD=$T/old_tree; mkdir -p "$OLD" && tar -xzf .gpu/old_tree.tar.gz -C "$OLD"
  (cd "$OLD" && PYTHONPATH=$OLD:$T/vtk_site:$T/warp_site sw 90 speed_sweep_old --sizes 24k,1M --profile --min-seconds 0.8)
  sw 40 wcsph_1M --sizes 1M --variants conventional --set solver.method=wcsph --min-seconds 1
  (cd "$OLD" && PYTHONPATH=$OLD:$T/vtk_site:$T/warp_site sw 40 wcsph_1M_old --sizes 1M --variants conventional --set solver.method=wcsph --min-seconds 1)
  sw 50 speed_cells2 --sizes 24k,1M --profile --min-seconds 0.8 --set solver.grid_cells_per_support=2
  J=$OUT/table1_10x.jsonl
  b 50 sample_scenes/dam_break.toml --frames 149 --warmup 1 --set particles.spacing=0.00928 $OFF --label dam240k_conventional ;;
s5a)  # session 5, before/after in one call: the old tree (.gpu/old_tree.tar.gz), the reductions + slot-major lists alone
  # (.gpu/mid_tree.tar.gz), and this tree (+ fused method walks); each tree compiles its own modules
  OLD=$T/old_tree; mkdir -p "$OLD" && tar -xzf .gpu/old_tree.tar.gz -C "$OLD"
  MID=$T/mid_tree; mkdir -p "$MID" && tar -xzf .gpu/mid_tree.tar.gz -C "$MID"
  TURBSPH_TEST_DEVICE=cuda timeout 150 python -m pytest -q -x -p no:cacheprovider tests/test_reductions.py tests/test_kernels_neighbors.py \
    tests/test_graph.py tests/test_turbulence.py > "$OUT/cuda_tests_s5.log" 2>&1; echo "cuda tests rc=$?"; tail -2 "$OUT/cuda_tests_s5.log"
  sw 80 speed_new --sizes 24k,1M --profile --min-seconds 0.8
  (cd "$OLD" && PYTHONPATH=$OLD:$T/vtk_site:$T/warp_site sw 100 speed_old --sizes 24k,1M --profile --min-seconds 0.8)
  (cd "$MID" && PYTHONPATH=$MID:$T/vtk_site:$T/warp_site sw 100 speed_mid --sizes 24k,1M --profile --min-seconds 0.8)
  sw 30 wcsph_1M_new --sizes 1M --variants conventional --set solver.method=wcsph --min-seconds 1
  (cd "$OLD" && PYTHONPATH=$OLD:$T/vtk_site:$T/warp_site sw 30 wcsph_1M_old --sizes 1M --variants conventional --set solver.method=wcsph --min-seconds 1)
  sw 30 speed_24k_graph --sizes 24k --loops graph,host --min-seconds 0.8
  sw 30 particle_major_1M --sizes 1M --min-seconds 1 --neighbor-layout particle-major ;;
s5d)  # session 5, after the lost s5c call (no VTK needed: .gpu/b and the VTK wheel do not fit one call together): the sweep
  # 24k-4M profiled, and the previous tree (.gpu/mid_tree.tar.gz: 4096-thread reductions) at 24k and 1M
  sw 200 speed_sweep_s5 --sizes 24k,250k,1M,4M --profile --min-seconds 0.8
  MID=$T/mid_tree; rm -rf "$MID"; mkdir -p "$MID" && tar -xzf .gpu/mid_tree.tar.gz -C "$MID"
  (cd "$MID" && PYTHONPATH=$MID:$T/vtk_site:$T/warp_site sw 100 speed_prev --sizes 24k,1M --profile --min-seconds 0.8) ;;
s5e)  # CUDA tests of the fused walks, graphs and reductions; Table 1's dam pair (`turbsph run`, host loop); needs VTK
  TURBSPH_TEST_DEVICE=cuda timeout 150 python -m pytest -q -p no:cacheprovider tests/test_graph.py tests/test_turbulence.py tests/test_reductions.py \
    > "$OUT/cuda_tests_s5e.log" 2>&1; echo "cuda tests rc=$?"; tail -2 "$OUT/cuda_tests_s5e.log"
  run dam_break_method 60 sample_scenes/dam_break.toml
  run dam_break_conventional 45 sample_scenes/dam_break.toml $OFF
  for n in dam_break_method dam_break_conventional; do tail -1 "$R/$n/timings.csv" 2>/dev/null; done
  (cd "$R" && tar -czf "$OUT/dam_break_runs.tgz" *.log */run.json */timings.csv) ;;
s5f)  # this tree against .gpu/mid_tree.tar.gz (in session 5: the slot-order grid points, Finding 11, measured neutral and
  # reverted), same call; where a frame's time goes beyond its steps (pipelines/device_runs/frame_phases.py)
  sw 90 pts_new --sizes 24k,1M --loops graph,host --min-seconds 1
  MID=$T/mid_tree; rm -rf "$MID"; mkdir -p "$MID" && tar -xzf .gpu/mid_tree.tar.gz -C "$MID"
  (cd "$MID" && PYTHONPATH=$MID:$T/vtk_site:$T/warp_site sw 110 pts_old --sizes 24k,1M --loops graph,host --min-seconds 1)
  sw 90 pts_new_profiled --sizes 24k,1M --profile --min-seconds 0.8
  timeout 150 python -m pipelines.device_runs.frame_phases --sizes 24k,1M --frames 10 --json "$OUT/frame_phases.json" 2>&1 | grep '^{' ;;
s5g)  # threads per block of a step's per-particle kernels: 256 (Warp's default), 64, 128, on step graphs
  for bd in 256 64 128; do sw 60 blockdim_$bd --sizes 24k,1M --loops graph --min-seconds 0.6 --block-dim $bd; done ;;
largest)  # LARGEST=N: the dam break with the full method at N particles (the direct probe of the card's capacity)
  ( while sleep 5; do nvidia-smi --query-gpu=memory.used --format=csv,noheader; done ) > "$OUT/largest_memory.txt" 2>&1 &
  timeout 540 python -m pipelines.cli bench speed --device cuda --sizes "$LARGEST" --variants method --loops host --min-seconds 0 \
    --warmup-steps 1 --batch 2 --json "$OUT/speed_largest.json" 2>&1 | grep -v '^Module' | tail -6
  kill %1 2>/dev/null; sort -n "$OUT/largest_memory.txt" | tail -1 ;;
s5c)  # 24k-4M profiled; the largest dam break with the full method that 85 % of the card holds (measured B/particle)
  sw 200 speed_250k_4M --sizes 24k,250k,1M,4M --profile --min-seconds 0.8
  LARGEST=${LARGEST:-$(largest_fit "$OUT/speed_250k_4M.json")}
  echo "largest probe: $LARGEST particles"
  ( while sleep 10; do nvidia-smi --query-gpu=memory.used --format=csv,noheader; done ) > "$OUT/largest_memory.txt" 2>&1 &
  timeout 400 python -m pipelines.cli bench speed --device cuda --sizes "$LARGEST" --variants method --loops host --min-seconds 0 \
    --warmup-steps 1 --batch 2 --json "$OUT/speed_largest.json" 2>&1 | grep -v '^Module' | tail -6
  kill %1 2>/dev/null; tail -3 "$OUT/largest_memory.txt" ;;
s4b|s5b)  # after s4: the step-graph driver over whole runs (150 frames, both variants), sorting off at 10x, the stream pair
  TURBSPH_TEST_DEVICE=cuda timeout 60 python -m pytest -q -x -p no:cacheprovider tests/test_graph.py tests/test_turbulence.py \
    > "$OUT/cuda_tests_s4b.log" 2>&1; echo "cuda tests rc=$?"; tail -2 "$OUT/cuda_tests_s4b.log"
  timeout 60 python - <<'PY' 2>&1 | grep -v '^Module' | tee "$OUT/step_graph_runs.txt"
import time
import numpy as np
import warp as wp
wp.config.quiet = True
from solver.scene import CONVENTIONAL_OVERRIDES, load_scene
from solver.simulation import Simulation, SimulationError
for name, ov in (("method", []), ("conventional", list(CONVENTIONAL_OVERRIDES))):
    sim = Simulation(load_scene("sample_scenes/dam_break.toml", ov), device="cuda", graph="step")
    t0, done, err = time.perf_counter(), 0, None
    try:
        for _ in range(150):
            sim.advance_frame()
            done += 1
    except SimulationError as e:
        err = str(e)
    f = sim.frame()
    print(f"{name}: graph={sim.use_graph} ({sim.graph_reason}) frames={done} steps={f.step} t={f.time:.3f} "
          f"finite={bool(np.isfinite(f.positions).all())} wall={time.perf_counter() - t0:.1f}s error={err}")
PY
  J=$OUT/table1_10x_sort.jsonl
  b 60 sample_scenes/dam_break.toml --frames 149 --warmup 1 --set particles.spacing=0.00928 --set solver.sort_every=0 --label dam240k_method_sort0
  b 50 sample_scenes/dam_break.toml --frames 149 --warmup 1 --set particles.spacing=0.00928 --label dam240k_method_sort1
  run stream_method 60 sample_scenes/stream.toml
  run stream_conventional 50 sample_scenes/stream.toml $OFF
  (cd "$R" && tar -czf "$OUT/stream_runs.tgz" *.log */run.json */timings.csv) ;;
sweep|rest)
  timeout 330 python -m pipelines.cli bench speed --device cuda --sizes "${SIZES:-24k,250k,1M,4M}" --loops "${LOOPS:-graph,host}" --profile --min-seconds 1.5 \
    --json "$OUT/speed_sweep.json" --markdown "$OUT/speed_sweep.md" 2>&1 | grep -v '^Module' | tail -45
  LARGEST=${LARGEST:-$(largest_fit "$OUT/speed_sweep.json")}
  echo "largest probe: $LARGEST particles"
  [ "$LARGEST" != skip ] && timeout 200 python -m pipelines.cli bench speed --device cuda --sizes "$LARGEST" --variants method --min-seconds 0 --warmup-steps 1 --batch 2 \
    --json "$OUT/speed_largest.json" 2>&1 | grep -v '^Module' | tail -4
  nvidia-smi --query-gpu=memory.used,memory.total --format=csv
  timeout 120 python -m pipelines.cli bench poisson --device cuda --sizes 24k,96k,384k,1.5M --json "$OUT/poisson.json" 2>&1 | grep -v '^Module' | tail -8
  [ "$MODE" = sweep ] && exit 0 ;&
long)
  lr() { python -m pipelines.cli bench long-run "$@" --device cuda --max-wall-seconds "${LONG_WALL:-500}" 2>&1 | grep -v '^Module' | tail -2; }
  lr sample_scenes/dam_break.toml --label method --json "$OUT/long_dam_break_method.json" &
  lr sample_scenes/stream.toml --set emitters.0.stop=1000 --label method --json "$OUT/long_stream_method.json" &
  [ -z "${LONG_TWO:-}" ] && lr sample_scenes/dam_break.toml $OFF --label conventional --json "$OUT/long_dam_break_conventional.json" &
  wait ;;
esac
