#!/usr/bin/env bash
# The device measurements still open (issues 34, 37, 38), as three bounded calls of at most 600 s each, printed to $OUT.
# Run on the device machine with carry [".whl"] (wheels: ../shared/device/wheels.sh; Meta-World scenes into
# .whl/mwslim/: .venv/bin/python benchmarks/metaworld_assets.py):
#   bash benchmarks/gpu_session.sh 1   the ant's and the humanoid's Newton caps through the trial wrapper -> caps_*.txt
#   bash benchmarks/gpu_session.sh 2   the 30-member Ant-Dir program at the ant's 6 / 6 caps           -> members.txt
#                                      raw stepping of the reference models at 1024 and 16384 envs     -> bench_envs.txt
#   bash benchmarks/gpu_session.sh 3   ML1 Pick-Place's raw MJX stepping at 1024 and 16384 envs        -> bench_metaworld.txt
# Each timeout is sized from session 31's H100 calls (BENCHMARKS.md): an ant cap's first call ~50 s, a humanoid
# cap's ~110 s, the 30-member program's compile 193 s and chunks 8 s, pick-place's compile 72 s.
# (training runs go through benchmarks/campaign.py PLAN instead)
set -u
source benchmarks/device_setup.sh > "$OUT/setup.log" 2>&1 || { cat "$OUT/setup.log"; exit 1; }
nvidia-smi --query-gpu=name,memory.total --format=csv | tee "$OUT/gpu.txt"
quiet() { grep -v -i "warp"; }
case "${1:-1}" in
  1)
    timeout 170 python3 benchmarks/solver_caps.py --speed-only --tasks ant_dir --caps 10/10 6/6 4/4 --batch 4096 2>&1 \
      | quiet | tee "$OUT/caps_ant.txt"
    timeout 360 python3 benchmarks/solver_caps.py --speed-only --tasks humanoid_dir --caps 10/10 50/50 4/4 \
      --batch 4096 2>&1 | quiet | tee "$OUT/caps_humanoid.txt" ;;
  2)
    timeout 250 python3 benchmarks/bench_members.py --cases hn --chunks 2 --updates-per-chunk 5 2>&1 | quiet \
      | tee "$OUT/members.txt"
    timeout 300 python3 benchmarks/bench_envs.py --modes raw --model reference --batch 1024 16384 --steps 50 \
      --reps 2 2>&1 | quiet | tee "$OUT/bench_envs.txt" ;;
  3)
    timeout 250 python3 benchmarks/bench_metaworld.py --envs 1024 16384 2>&1 | quiet | tee "$OUT/bench_metaworld.txt" ;;
  *) echo "usage: bash benchmarks/gpu_session.sh 1|2|3" >&2; exit 2 ;;
esac
