#!/usr/bin/env bash
# The device measurements still open (issues 34, 37, 38), as five bounded calls of at most 600 s each, printed to $OUT.
# Run on the device machine with carry [".whl"] (wheels: ../shared/device/wheels.sh; Meta-World scenes into
# .whl/mwslim/: .venv/bin/python benchmarks/metaworld_assets.py):
#   bash benchmarks/gpu_session.sh 1   brax's humanoid at 16384 envs, the one cell of issue 34's cost table still open
#                                      (sessions 33-34 measured both models at 1024 and 4096, the reference at 16384)
#                                                                                                      -> bench_humanoid.txt
#   bash benchmarks/gpu_session.sh 2   the ant (6 / 6) and the humanoid (10 / 10) at 4096 envs, with the tasks' RK4
#                                      (MuJoCo's quaternion integration) and with MJX's rungekutta4    -> rk4.txt
#   bash benchmarks/gpu_session.sh 3   ML1 Pick-Place's raw MJX stepping at 16384 envs                 -> bench_metaworld.txt
#                                      the 30-member Ant-Dir program and its raw env row (6 / 6 caps)  -> members.txt
#   bash benchmarks/gpu_session.sh 4   Cheetah-Dir's 5-member Standard and 30-member HN programs alone, to set against
#                                      their rates side by side (BENCHMARKS.md, session 34)        -> members_cheetah.txt
#   bash benchmarks/gpu_session.sh 5   native Meta-World from the compiled loop on the machine's CPU cores (0, 8, 16
#                                      workers) beside MJX Pick-Place at the same 1536 envs; native ML10's ten training
#                                      classes at 200 envs                                         -> host_metaworld.txt
# Each timeout is sized from sessions 32 (H100) and 33 (H200): brax's models compile in 10-18 s, the reference
# humanoid in 73-99 s, the reference ant in 39-56 s, pick-place in ~70 s, the 30-member program in 159 s.
# Rows print as they finish, so a call cut by its timeout keeps the rows before the cut (call 1 runs until 585 s
# after the script started, setup included).
# (training runs go through benchmarks/campaign.py PLAN instead)
set -u
source benchmarks/device_setup.sh > "$OUT/setup.log" 2>&1 || { cat "$OUT/setup.log"; exit 1; }
nvidia-smi --query-gpu=name,memory.total --format=csv | tee "$OUT/gpu.txt"
quiet() { grep -v -i "warp"; }
case "${1:-1}" in
  1)
    timeout $((585 - SECONDS)) python3 benchmarks/bench_envs.py --modes raw --model brax --tasks humanoid_dir \
      --batch 16384 --steps 50 --reps 2 2>&1 | quiet | tee "$OUT/bench_humanoid.txt" ;;
  2)
    for flag in "" --mjx-rk4; do
      timeout 130 python3 benchmarks/solver_caps.py --speed-only $flag --tasks ant_dir --caps 6/6 --batch 4096 2>&1 \
        | quiet | tee -a "$OUT/rk4.txt"
      timeout 150 python3 benchmarks/solver_caps.py --speed-only $flag --tasks humanoid_dir --caps 10/10 --batch 4096 \
        2>&1 | quiet | tee -a "$OUT/rk4.txt"
    done ;;
  3)
    timeout 250 python3 benchmarks/bench_metaworld.py --envs 16384 2>&1 | quiet | tee "$OUT/bench_metaworld.txt"
    timeout 300 python3 benchmarks/bench_members.py --cases hn --chunks 2 --updates-per-chunk 5 2>&1 | quiet \
      | tee "$OUT/members.txt" ;;
  4)
    timeout 240 python3 benchmarks/bench_members.py --task cheetah_dir --cases standard hn --chunks 2 \
      --updates-per-chunk 4 2>&1 | quiet | tee "$OUT/members_cheetah.txt" ;;
  5)
    timeout 240 python3 benchmarks/bench_metaworld.py --host --envs 192 1536 --steps 20 --workers 0 8 16 2>&1 | quiet \
      | tee "$OUT/host_metaworld.txt"
    timeout 150 python3 benchmarks/bench_metaworld.py --envs 1536 2>&1 | quiet | tee -a "$OUT/host_metaworld.txt"
    timeout 150 python3 benchmarks/bench_metaworld.py --host --host-env ml10_native --envs 200 --steps 10 \
      --workers 0 16 2>&1 | quiet | tee -a "$OUT/host_metaworld.txt" ;;
  *) echo "usage: bash benchmarks/gpu_session.sh 1|2|3|4|5" >&2; exit 2 ;;
esac
