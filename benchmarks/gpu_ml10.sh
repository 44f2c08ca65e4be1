#!/usr/bin/env bash
# One GPU call (carry [".whl"], with Meta-World's scene assets in .whl/mwslim/): ML10's MJX stepping at 1024 envs,
# with the contact census's exclusions and without them (every candidate pair), on the cheapest class (reach), a
# fixture (door-open) and the one with the most pairs (window-open); then every class and the mixture, as time
# allows. Output in $OUT/bench_ml10_*.txt.
set -u
source benchmarks/device_setup.sh > "$OUT/setup.log" 2>&1 || { cat "$OUT/setup.log"; exit 1; }
quiet() { grep -v "warp"; }
three="reach-v3 door-open-v3 window-open-v3"
timeout 200 python3 benchmarks/bench_ml10.py --envs 1024 --no-mixture --classes $three 2>&1 | quiet \
  | tee "$OUT/bench_ml10_census.txt"
timeout 150 python3 benchmarks/bench_ml10.py --envs 1024 --no-mixture --all-pairs --classes reach-v3 door-open-v3 2>&1 \
  | quiet | tee "$OUT/bench_ml10_all_pairs.txt"
timeout 200 python3 benchmarks/bench_ml10.py --envs 1024 2>&1 | quiet | tee "$OUT/bench_ml10_every_class.txt"
