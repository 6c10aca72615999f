#!/usr/bin/env bash
# One device call: probe_step.py under each XLA flag set; JSON + log into $OUT (or /tmp/probe).
# Usage (on the GPU machine, after the wheel install): bash benchmarks/probe_gpu.sh [extra args]
set -u
out=${OUT:-/tmp/probe}; mkdir -p "$out"
probe() { local label=$1; shift; echo "=== $label"; python3 benchmarks/probe_step.py --label "$label" --json "$out/probe_$label.json" "$@" 2>&1 | grep -v "^WARNING\|^I0000\|^W0000" | tee -a "$out/probe.log"; }
probe default --naive ours masked dense aligned --loops while scan --profile --checkpoint "$@"
APFJAX_GPU_DETERMINISTIC=0 probe nondet --naive ours dense --loops while scan "$@"
XLA_FLAGS=--xla_gpu_enable_command_buffer= probe nocmdbuf --loops while scan "$@"
XLA_FLAGS="--xla_gpu_enable_command_buffer=+WHILE,+CONDITIONAL --xla_gpu_command_buffer_unroll_loops=true" probe cmdbuf_while --loops scan while "$@"
probe tf32 --set train.matmul_precision=tensorfloat32 --naive ours dense aligned --loops scan "$@"
