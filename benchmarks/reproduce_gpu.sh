#!/usr/bin/env bash
# Table 1 runs on the GPU machine (issue 7), one experiment after another, each 5 seeds vmapped:
#
#   source benchmarks/device_setup.sh
#   FRAMES=2e7 DEST=$OUT/runs bash benchmarks/reproduce_gpu.sh cheetah_dir_standard cheetah_dir_bias ...
#
# Runs train in /tmp (their checkpoints hold the VAE's trial buffer: GBs) with only the final checkpoint
# saved; what is kept per run is copied to $DEST/<experiment>: summary.json, metrics.csv, config.json,
# curve.png (what `hyperjax report` reads), and run.log (what the run printed). Extra config overrides:
# SET="num_envs=1024 ...". RUN_TIMEOUT=520 interrupts a run (SIGINT, as Ctrl-C) after that many seconds, so a
# run cut by the call's time limit still leaves its metrics.csv, config.json and run.log to copy (no summary).
# PACK=1 writes each run's files as one $DEST/<experiment>.tgz instead (the project's device machine returns at
# most 8 files per call; unpack with `tar -xzf <experiment>.tgz -C results/...`).
set -u
: "${FRAMES:?set FRAMES, e.g. FRAMES=2e7}" "${DEST:?set DEST, e.g. DEST=\$OUT/runs}"
SEEDS=${SEEDS:-5}
# hypernetwork rows of one task (kaiming, hfi, bias, ...) compile to the same program: compile it once
export JAX_COMPILATION_CACHE_DIR=${JAX_COMPILATION_CACHE_DIR:-/tmp/hyperjax_jax_cache}
# A fresh machine compiles each program again (40-55 s for a MuJoCo task). A cache that an earlier call
# returned (for the default folder: `tar -czf $OUT/jaxcache.tgz -C /tmp hyperjax_jax_cache`), unpacked here
# into the git-ignored .jaxcache/ and named in `carry`, is restored first. Entries are keyed by program, card
# and jax version, so one from another card is simply not hit. (bench_gpu.py uses no cache: its compile
# seconds are measured.)
carried=.jaxcache/$(basename "$JAX_COMPILATION_CACHE_DIR")
if [ -d "$carried" ]; then mkdir -p "$JAX_COMPILATION_CACHE_DIR" && cp -r "$carried/." "$JAX_COMPILATION_CACHE_DIR/"; fi
mkdir -p "$DEST"
for exp in "$@"; do
  run=/tmp/hyperjax_runs/$exp
  rm -rf "$run"
  mkdir -p "$DEST/$exp"
  timeout -s INT "${RUN_TIMEOUT:-0}" python3 -m hyperjax.cli run "$exp" --seeds "$SEEDS" --frames "$FRAMES" --out "$run" --quiet \
    --set checkpoint_every=1000000 ${SET:-} 2>&1 | grep -v Warning | tee "$DEST/$exp/run.log" | tail -3
  cp "$run"/{summary.json,metrics.csv,config.json,curve.png} "$DEST/$exp/" || echo "$exp: run did not finish; kept what it wrote"
  rm -rf "$run/checkpoints"
  if [ "${PACK:-0}" = 1 ]; then tar -czf "$DEST/$exp.tgz" -C "$DEST" "$exp" && rm -rf "${DEST:?}/$exp"; fi
done
