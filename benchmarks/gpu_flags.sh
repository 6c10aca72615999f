#!/usr/bin/env bash
# One device call: the step probe under each GPU determinism mode of
# APFJAX_GPU_DETERMINISTIC (1, autotuned, 0; see apfjax/settings.py), each in a fresh
# process without the compile cache. The autotuned mode runs twice: equal digests mean
# that a fresh compile (autotuned again) reproduced the numbers bitwise.
# Files land in $OUT: flags.log and probe_<mode>_<n>.json.
set -u
cfg=${CONFIG:-configs/paper.yaml}
out=${OUT:-/tmp/gpu_flags}; mkdir -p "$out"
n=0
for mode in ${MODES:-1 autotuned autotuned 0}; do
  n=$((n + 1))
  APFJAX_GPU_DETERMINISTIC=$mode APFJAX_CACHE_DIR= python3 benchmarks/probe_step.py --config "$cfg" \
    --naive ours dense ${NAIVE:-} --profile ${BEFORE:+--before} --label "determinism=$mode" --json "$out/probe_${mode}_$n.json" 2>&1 \
    | grep -v "^WARNING\|^I0000\|^W0000\|Failed to import warp" | tee -a "$out/flags.log"
done
summary=$(grep -h "^summary:" "$out/flags.log"); echo "$summary" | tee -a "$out/flags.log"
