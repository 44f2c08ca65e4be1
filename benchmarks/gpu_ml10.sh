#!/usr/bin/env bash
# One GPU call (carry [".whl"], with Meta-World scenes in .whl/mwslim/ by benchmarks/metaworld_assets.py): ML10's MJX stepping at 1024 envs on
# reach-v3, with the contact census's exclusions, without them (every candidate pair), and with the solver capped at
# 10 / 10 (Meta-World's 50 / 50 otherwise); then two fixtures with the census (door-close, and window-open, the class
# with the most pairs), and door-close with the hand mesh colliding (`hand_mesh_collision`; its census run is in
# the fixtures row's class list). 10 env steps per timed call: a class's first call (compile + one call) takes
# about 100 s; the caps below sum to 590 s.
# Output in $OUT/bench_ml10_*.txt.
set -u
source benchmarks/device_setup.sh > "$OUT/setup.log" 2>&1 || { cat "$OUT/setup.log"; exit 1; }
quiet() { grep -v "warp"; }
bench() {  # seconds, output name, bench_ml10.py arguments...
  local limit=$1 name=$2; shift 2
  timeout "$limit" python3 benchmarks/bench_ml10.py --envs 1024 --steps 10 --no-mixture "$@" 2>&1 | quiet \
    | tee "$OUT/bench_ml10_$name.txt"
}
bench 120 census --classes reach-v3
bench 120 all_pairs --all-pairs --classes reach-v3
bench 100 solver10 --solver 10 10 --classes reach-v3
bench 150 fixtures --classes door-close-v3 window-open-v3
bench 100 hand --hand-mesh --classes door-close-v3
