#!/usr/bin/env bash
# One GPU call of measurements that need a device (issues 33, 34, 37, 38), each bounded, printed to $OUT:
#   raw MJX stepping, reference vs brax models, 1024/4096/16384 envs           -> bench_envs.txt
#   the 30-member six-scheme Ant-Dir program and 5-member Standard vs raw env    -> bench_members.txt
#   naive Kaiming's first update by layout and matmul precision                  -> kaiming.txt
#   Meta-World Pick-Place on MJX: raw stepping and the scripted policy's success -> bench_metaworld.txt
# Run it on the device machine with carry [".whl"]:  bash benchmarks/gpu_session.sh
# (training runs go through benchmarks/campaign.py PLAN instead)
set -u
source benchmarks/device_setup.sh > "$OUT/setup.log" 2>&1 || { cat "$OUT/setup.log"; exit 1; }
nvidia-smi --query-gpu=name,memory.total --format=csv | tee "$OUT/gpu.txt"
quiet() { grep -v "warp"; }
# each script sized to print all its rows within its timeout, the four within one 600 s call (BENCHMARKS.md,
# session 26: the scripts' defaults did not fit; session 28: bench_members' 25-update chunks did not either: on the
# reference ant, 43.6k raw env-steps/s at 4096 envs, one chunk of 30 members is 2.4M env steps, about a minute)
timeout 150 python3 benchmarks/bench_envs.py --modes raw --model reference,brax --batch 4096 --steps 100 --reps 2 2>&1 \
  | quiet | tee "$OUT/bench_envs.txt"
timeout 220 python3 benchmarks/bench_members.py --chunks 2 --updates-per-chunk 5 2>&1 | quiet | tee "$OUT/bench_members.txt"
timeout 100 python3 benchmarks/kaiming_diagnosis.py cheetah_dir_kaiming+large_batch 2>&1 | quiet | tee "$OUT/kaiming.txt"
timeout 80 python3 benchmarks/bench_metaworld.py --envs 4096 2>&1 | quiet | tee "$OUT/bench_metaworld.txt"
