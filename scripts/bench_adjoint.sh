#!/usr/bin/env bash
# Adjoint against taped gradients (issue 16): peak RSS and seconds per epoch of the
# ODE models at 1-minute resolution with dopri5 at rtol/atol 1e-3/1e-4 and
# 1e-6/1e-7, with and without `solver.adjoint`, one release run per row, side by
# side. A benchmark, not a test; writes results/adjoint_cost.md. Peak RSS is measured
# from the end of data loading (bench-train resets the peak there): "peak" is the
# process's peak during training, "training" what training added to the resident data.
#
# Usage: scripts/bench_adjoint.sh [BATCHES] [MODELS...]
#   BATCHES: training batches of 64 per run (default 5; the epoch is cut to them)
#   MODELS:  configs/mortality/<model>.yaml names (default: the ODE models)
set -euo pipefail
cd "$(dirname "$0")/.."
batches=${1:-5}
shift || true
models=${*:-ode_rnn ode_grud ext_ode_grud latent_ode_rnn latent_ode_ode latent_ode_poisson}
source scripts/common.sh
cargo build --release --quiet
out=results/adjoint_cost.md
mkdir -p results
{
  echo "# Adjoint against taped gradients: memory and time per epoch"
  echo
  echo "Made by \`scripts/bench_adjoint.sh $batches\` at commit $(git rev-parse --short HEAD): mortality, fold 0,"
  echo "1-minute resolution, dopri5, $batches training batches of 64 per run (s/epoch is for those batches);"
  echo "release build, one run per row on $(nproc) cores. RHS evals counts the forward solves only. Peak RSS"
  echo "is the peak during training (reset once the data are loaded); training MiB is that peak less the"
  echo "resident size at the start of training (the data)."
  echo
  echo "| model | rtol/atol | adjoint | s/epoch | RHS evals | peak RSS MiB | training MiB |"
  echo "|---|---|---|---|---|---|---|"
} >"$out"
for model in $models; do
  for tol in '1.0e-3 1.0e-4' '1.0e-6 1.0e-7'; do
    set -- $tol
    for adjoint in false true; do
      solver="{method: dopri5, rtol: $1, atol: $2, adjoint: $adjoint}"
      line=$(target/release/odegrud bench-train --config "configs/mortality/$model.yaml" --epochs 1 \
        --set "model.solver=$solver" --set "data.resolution_minutes=1" \
        --set "training.max_batches_per_epoch=$batches" 2>/dev/null | tail -n 1)
      python3 - "$model" "$1/$2" "$adjoint" "$line" >>"$out" <<'PY'
import json, sys
model, tol, adjoint, line = sys.argv[1:]
r = json.loads(line)
assert r["peak_rss_reset_after_loading"], "the kernel refused to reset the peak RSS: the peak includes data loading"
print(f"| {model} | {tol} | {adjoint} | {r['seconds'] / r['epochs']:.1f} | {r['nfe_per_epoch']:.0f} | {r['peak_rss_mib']:.0f} | {r['training_rss_mib']:.0f} |")
PY
    done
  done
done
cat "$out"
