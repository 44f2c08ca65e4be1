#!/usr/bin/env bash
# The device measurements still open (issues 34, 37, 38), as three bounded calls of at most 600 s each, printed to $OUT.
# Run on the device machine with carry [".whl"] (wheels: ../shared/device/wheels.sh; Meta-World scenes into
# .whl/mwslim/: .venv/bin/python benchmarks/metaworld_assets.py):
#   bash benchmarks/gpu_session.sh 1   raw stepping of brax's models at 1024 and 16384 envs          -> bench_brax.txt
#                                      the reference humanoid's raw stepping at 16384 envs            -> bench_humanoid.txt
#   bash benchmarks/gpu_session.sh 2   ML1 Pick-Place's raw MJX stepping at 16384 envs                -> bench_metaworld.txt
#                                      the 30-member Ant-Dir program and its raw env row (6 / 6 caps)  -> members.txt
#   bash benchmarks/gpu_session.sh 3   the ant and the humanoid at 4096 envs with MuJoCo 4's RK4 quaternions -> caps.txt
# Each timeout is sized from session 32's H100 calls (BENCHMARKS.md): brax's models compile in 8-18 s, the reference
# humanoid in ~90 s, pick-place in ~70 s, the 30-member program in 159 s (chunks 6.3 s).
# (training runs go through benchmarks/campaign.py PLAN instead)
set -u
source benchmarks/device_setup.sh > "$OUT/setup.log" 2>&1 || { cat "$OUT/setup.log"; exit 1; }
nvidia-smi --query-gpu=name,memory.total --format=csv | tee "$OUT/gpu.txt"
quiet() { grep -v -i "warp"; }
case "${1:-1}" in
  1)
    timeout 200 python3 benchmarks/bench_envs.py --modes raw --model brax --batch 1024 16384 --steps 50 --reps 2 2>&1 \
      | quiet | tee "$OUT/bench_brax.txt"
    timeout 330 python3 benchmarks/bench_envs.py --modes raw --model reference --tasks humanoid_dir --batch 16384 \
      --steps 50 --reps 2 2>&1 | quiet | tee "$OUT/bench_humanoid.txt" ;;
  2)
    timeout 250 python3 benchmarks/bench_metaworld.py --envs 16384 2>&1 | quiet | tee "$OUT/bench_metaworld.txt"
    timeout 300 python3 benchmarks/bench_members.py --cases hn --chunks 2 --updates-per-chunk 5 2>&1 | quiet \
      | tee "$OUT/members.txt" ;;
  3)
    timeout 150 python3 benchmarks/solver_caps.py --speed-only --tasks ant_dir --caps 6/6 --batch 4096 2>&1 | quiet \
      | tee "$OUT/caps.txt"
    timeout 250 python3 benchmarks/solver_caps.py --speed-only --tasks humanoid_dir --caps 10/10 --batch 4096 2>&1 \
      | quiet | tee -a "$OUT/caps.txt" ;;
  *) echo "usage: bash benchmarks/gpu_session.sh 1|2|3" >&2; exit 2 ;;
esac
