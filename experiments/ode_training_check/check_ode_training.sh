#!/usr/bin/env bash
# Trains ODE-GRU-D and Extended ODE-GRU-D on set-a with rk4 and with dopri5
# (rtol 1e-3, atol 1e-4), on the hourly grid and at 1-minute resolution, for a few
# batches each, and writes experiments/ode_training_check/ode_training_check.md: losses must stay finite
# (the trainer stops with an error otherwise), with the solver work and memory.
#
# Usage: experiments/ode_training_check/check_ode_training.sh [BATCHES]   (default 10 batches of 64 per combination)
set -euo pipefail
cd "$(dirname "$0")/../.."
batches=${1:-10}
source scripts/common.sh
cargo build --release --quiet
out=experiments/ode_training_check/ode_training_check.md
mkdir -p results
{
  echo "# ODE-GRU-D models train on set-a with rk4 and dopri5, hourly and at 1 minute"
  echo
  echo "Made by \`experiments/ode_training_check/check_ode_training.sh $batches\` at commit $(git rev-parse --short HEAD): $batches training batches of 64 (mortality, fold 0) per row;"
  echo "a non-finite loss would have stopped the run with an error. Peak RSS: the peak during training (bench-train"
  echo "resets it once the data are loaded, so it includes the resident data but not the loading)."
  echo
  echo "| model | resolution | solver | samples/s | RHS evals | peak RSS MiB |"
  echo "|---|---|---|---|---|---|"
} >"$out"
for model in ode_grud ext_ode_grud; do
  for res in 60 1; do
    for solver in '{method: rk4, max_step: 1.0}' '{method: dopri5, rtol: 1.0e-3, atol: 1.0e-4}'; do
      line=$(target/release/odegrud bench-train --config "configs/mortality/$model.yaml" --epochs 1 \
        --set "model.solver=$solver" --set "data.resolution_minutes=$res" \
        --set "training.max_batches_per_epoch=$batches" 2>/dev/null | tail -n 1)
      python3 - "$model" "$res" "$solver" "$line" >>"$out" <<'PY'
import json, sys
model, res, solver, line = sys.argv[1:]
r = json.loads(line)
print(f"| {model} | {res} min | `{solver}` | {r['samples_per_sec']:.0f} | {r['nfe_per_epoch']:.0f} | {r['peak_rss_mib']:.0f} |")
PY
    done
  done
done
cat "$out"
