#!/usr/bin/env bash
# One device call: the chunk probe (deterministic ops) under extra XLA flag sets, each
# in a fresh process without the compile cache; a set runs twice, so that equal
# digests show a fresh compile reproducing the numbers. The baseline process also dumps
# its optimized HLO (chunk_hlo.txt.gz), to name the fusions of the kernel profile.
# First, with AUTHORS_LR=1, the paper protocol with the authors' learning rates
# (run directory without checkpoints in alr.tgz). Files land in $OUT.
set -u
out=${OUT:-/tmp/gpu_explore}; mkdir -p "$out"
probe() {  # label, extra XLA flags
  XLA_FLAGS="$2" APFJAX_CACHE_DIR= python3 benchmarks/probe_step.py --chunk --profile --label "$1" \
    --json "$out/probe_$1.json" 2>&1 | grep -v "^WARNING\|^I0000\|^W0000\|Failed to import warp" | tee -a "$out/explore.log"
}
if [ "${AUTHORS_LR:-0}" = 1 ]; then
  t0=$(date +%s.%N)
  APFJAX_CACHE_DIR=/tmp/jc python3 run.py --config configs/paper.yaml --set agent.actor_lr=0.001 \
    --set agent.critic_lr=0.002 --set apf.lr=0.002 --out /tmp/paper_alr > "$out/alr.log" 2>&1
  echo "rc=$? wall incl. startup, compile and report: $(python3 -c "print(round($(date +%s.%N) - $t0, 1))") s" | tee -a "$out/alr.log"
  tar czf "$out/alr.tgz" --exclude=checkpoints -C /tmp paper_alr
fi
probe base "--xla_dump_to=/tmp/dump --xla_dump_hlo_as_text"
f=$(ls -S /tmp/dump/*after_optimizations.txt | head -1); gzip -c "$f" > "$out/chunk_hlo.txt.gz"
probe cublaslt "--xla_gpu_enable_cublaslt=true"
probe cublaslt2 "--xla_gpu_enable_cublaslt=true"
grep -h '"what": "chunk"' "$out/explore.log" | python3 -c "
import json, sys
for line in sys.stdin:
    r = json.loads(line)
    print(r['label'], round(r['us_per_step']), 'us/step', 'kernels', round(r.get('kernels_per_step', 0)), 'digest', r['digest'], r['repeats_identical'])
" | tee -a "$out/explore.log"
