#!/usr/bin/env bash
# One device call: the step probe (update variants, the training chunk with a kernel
# profile, the cost of a checkpoint), then the full paper protocol, timed.
# Files land in $OUT: probe.log, probe.json, $RUN.log, $RUN.tgz (the run directory
# without its checkpoints; RUN defaults to "run"). CONFIG picks another config (default
# configs/paper.yaml); PROBE=0 skips the probe; SETS adds run.py arguments (e.g.
# "--set agent.actor_lr=0.001"); LIMIT_S stops the run after that many seconds, so that
# several runs can share one device call.
set -u
cfg=${CONFIG:-configs/paper.yaml}
out=${OUT:-/tmp/gpu_session}; mkdir -p "$out"
if [ "${PROBE:-1}" != 0 ]; then
  python3 benchmarks/probe_step.py --config "$cfg" ${SETS:-} --naive ours masked dense unaligned --profile --checkpoint \
    --json "$out/probe.json" 2>&1 | grep -v "^WARNING\|^I0000\|^W0000" | tee "$out/probe.log"
fi
name=${RUN:-run}; run=/tmp/$name; log="$out/$name.log"
t0=$(date +%s.%N)
# its own compile cache, so that the quoted time includes a cold compile
APFJAX_CACHE_DIR=/tmp/jaxcache_$name timeout "${LIMIT_S:-3600}" \
  python3 run.py --config "$cfg" ${SETS:-} --out $run > "$log" 2>&1
echo "rc=$? run.py wall incl. startup, compile and report: $(python3 -c "print(round($(date +%s.%N) - $t0, 1))") s" | tee -a "$log"
cat $run/run_info.json | tee -a "$log"
tar czf "$out/$name.tgz" --exclude=checkpoints -C /tmp "$name"
