#!/usr/bin/env bash
# One device call: the chunk probe (deterministic ops) under extra XLA flag sets, each
# in a fresh process without the compile cache; a set runs twice, so that equal
# digests show a fresh compile reproducing the numbers. The baseline process also dumps
# its optimized HLO (chunk_hlo.txt.gz), to name the fusions of the kernel profile.
# Files land in $OUT: explore.log, probe_<label>.json, chunk_hlo.txt.gz.
set -u
out=${OUT:-/tmp/gpu_explore}; mkdir -p "$out"
probe() {  # label, extra XLA flags
  XLA_FLAGS="$2" APFJAX_CACHE_DIR= python3 benchmarks/probe_step.py --chunk --profile --label "$1" \
    --json "$out/probe_$1.json" 2>&1 | grep -v "^WARNING\|^I0000\|^W0000\|Failed to import warp" | tee -a "$out/explore.log"
}
probe base "--xla_dump_to=/tmp/dump --xla_dump_hlo_as_text"
f=$(ls -S /tmp/dump/*after_optimizations.txt | head -1); gzip -c "$f" > "$out/chunk_hlo.txt.gz"
probe cublaslt "--xla_gpu_enable_cublaslt=true"
probe cublaslt2 "--xla_gpu_enable_cublaslt=true"
summary=$(grep -h "^summary:" "$out/explore.log"); echo "$summary" | tee -a "$out/explore.log"
