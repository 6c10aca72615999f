#!/usr/bin/env bash
# One device call that measures, then uses what it measured:
#   1. probe_step.py in tf32: the naive update, while vs scan loop;
#   2. the full paper protocol (python run.py) with the faster loop in tf32, timed;
#   3. probe_step.py: update variants, both loops with a kernel profile, checkpoint cost.
# Everything lands in $OUT: probe.log, probe_*.json, run.log, run.tgz (the run directory
# without its checkpoints).
set -u
cfg=${CONFIG:-configs/paper.yaml}
out=${OUT:-/tmp/gpu_session}; mkdir -p "$out"
probe() { local label=$1; shift; echo "=== $label"; python3 benchmarks/probe_step.py --config "$cfg" --label "$label" \
  --json "$out/probe_$label.json" "$@" 2>&1 | grep -v "^WARNING\|^I0000\|^W0000" | tee -a "$out/probe.log"; }
probe tf32 --set train.matmul_precision=tensorfloat32 --naive ours --loops while scan
loop=$(python3 -c "
import json; rows = json.load(open('$out/probe_tf32.json'))
c = {r['what']: r['us_per_step'] for r in rows if r['what'].startswith('chunk:')}
print(min(c, key=c.get).split(':')[1])" 2>/dev/null || echo while)
echo "=== full protocol: tf32, episode_loop=$loop"
run=/tmp/run_paper
t0=$(date +%s.%N)
APFJAX_CACHE_DIR=/tmp/jaxcache_run python3 run.py --config "$cfg" --out $run --set train.matmul_precision=tensorfloat32 --set train.episode_loop=$loop > "$out/run.log" 2>&1
echo "rc=$? run.py wall incl. startup, compile and report: $(python3 -c "print(round($(date +%s.%N) - $t0, 1))") s" | tee -a "$out/run.log"
cat $run/run_info.json | tee -a "$out/run.log"
tar czf "$out/run.tgz" --exclude=checkpoints -C /tmp run_paper
probe fp32 --naive ours masked dense aligned --loops while scan --profile --checkpoint
probe tf32b --set train.matmul_precision=tensorfloat32 --naive dense aligned
