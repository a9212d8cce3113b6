#!/usr/bin/env bash
# Does training with adjoint gradients reach what taped training reaches (issue 16)?
# Trains each ODE model on mortality, fold 0, hourly grid, dopri5 at rtol/atol 1e-3/1e-4,
# with and without `model.solver.adjoint`, for a few epochs and several seeds, and writes
# experiments/adjoint_training/adjoint_training.md: best validation AUROC, the epoch-0 training loss (the first
# gradients' effect) and s/epoch for each (model, seed, adjoint). The seeds show the noise
# a difference is read against. Run folders go to checkpoints/adjoint_training/<commit>-<EPOCHS>epochs/
# (a rerun at another commit trains afresh; at the same commit finished runs are reused).
#
# Usage: experiments/adjoint_training/adjoint_training.sh [EPOCHS] [SEEDS] [MODELS...]
#   EPOCHS: default 5; SEEDS: default "0 1" (quoted list)
#   MODELS: configs/mortality/<model>.yaml names (default: ode_grud ext_ode_grud latent_ode_rnn)
set -euo pipefail
cd "$(dirname "$0")/../.."
epochs=${1:-5}
seeds=${2:-0 1}
shift 2 || shift $# || true
models=${*:-ode_grud ext_ode_grud latent_ode_rnn}
source scripts/common.sh
cargo build --release --quiet
runs=checkpoints/adjoint_training/$(git rev-parse --short HEAD)-${epochs}epochs
# A copy, so that a rebuild while this runs cannot swap the binary between runs.
mkdir -p "$runs"
cp target/release/odegrud "$runs/odegrud"
out=experiments/adjoint_training/adjoint_training.md
mkdir -p results
{
  echo "# Training with adjoint gradients against taped training"
  echo
  echo "Made by \`experiments/adjoint_training/adjoint_training.sh $epochs \"$seeds\" $models\` at commit $(git rev-parse --short HEAD):"
  echo "mortality, fold 0, hourly grid, dopri5 at rtol/atol 1e-3/1e-4, $epochs epochs (patience as configured),"
  echo "release build on $(nproc) cores. Best val AUROC: the best epoch's validation AUROC; epoch-0 loss: the"
  echo "training loss of the first epoch. s/epoch is wall time and only indicative (other work may share the machine)."
  echo
  echo "| model | seed | adjoint | best val AUROC | best epoch | epoch-0 train loss | s/epoch |"
  echo "|---|---|---|---|---|---|---|"
} >"$out"
for model in $models; do
  for seed in $seeds; do
    for adjoint in false true; do
      name="$model-seed$seed-adjoint_$adjoint"
      [ -f "$runs/$name/summary.json" ] || "$runs/odegrud" train --config "configs/mortality/$model.yaml" --fold 0 --seed "$seed" --out "$runs" \
        --set "output.run_name=$name" --set "training.epochs=$epochs" \
        --set "model.solver={method: dopri5, rtol: 1.0e-3, atol: 1.0e-4, adjoint: $adjoint}" \
        >"$runs/$name.log" 2>&1 || { echo "FAILED $name, see $runs/$name.log" >&2; echo "| $model | $seed | $adjoint | failed: $(tail -n 1 "$runs/$name.log") | | | |" >>"$out"; continue; }
      python3 - "$model" "$seed" "$adjoint" "$runs/$name" >>"$out" <<'PY'
import json, sys
model, seed, adjoint, run = sys.argv[1:]
s = json.load(open(f"{run}/summary.json"))
epochs = [json.loads(l) for l in open(f"{run}/metrics.jsonl") if l.strip()]
print(f"| {model} | {seed} | {adjoint} | {s['best_val_auroc']:.4f} | {s['best_epoch']} | {epochs[0]['train_loss']:.5f} | {s['mean_epoch_seconds']:.1f} |")
PY
    done
  done
done
cat "$out"
