#!/usr/bin/env bash
# Training cost of one epoch per model (mortality, fold 0's 2800 training records,
# batch 64, hidden 64, 1 thread, release build), one model after another, written to
# results/cost_per_epoch.md: seconds, samples/s, right-hand-side evaluations of the
# forward passes, peak RSS. Run it on an otherwise idle machine.
#
# Usage: scripts/bench_models.sh [EPOCHS]   (default 1)
set -euo pipefail
cd "$(dirname "$0")/.."
epochs=${1:-1}
source scripts/common.sh
cargo build --release --quiet
out=results/cost_per_epoch.md
mkdir -p results
rows=()
for cfg in configs/mortality/{grud,gru_mean,gru_forward,gru_simple,ode_grud,ext_ode_grud,ode_rnn,latent_ode_rnn,latent_ode_ode,latent_ode_poisson}.yaml \
           configs/mortality/ablations/{ode_grud_unit,ode_grud_dopri5}.yaml; do
  echo "timing $cfg" >&2
  rows+=("$(basename "$cfg" .yaml) $(target/release/odegrud bench-train --config "$cfg" --epochs "$epochs" 2>/dev/null | tail -n 1)")
done
# GRU-D recorded op by op on candle's tape (the machinery the ODE models use), for comparison.
echo "timing configs/mortality/grud.yaml with model.fused=false" >&2
rows+=("grud_taped $(target/release/odegrud bench-train --config configs/mortality/grud.yaml --set model.fused=false --epochs "$epochs" 2>/dev/null | tail -n 1)")
python3 - "$out" "$epochs" "${rows[@]}" <<'PY'
import json, sys
out, epochs, rows = sys.argv[1], sys.argv[2], sys.argv[3:]
parsed = [(r.split(" ", 1)[0], json.loads(r.split(" ", 1)[1])) for r in rows]
base = dict(parsed)["grud"]["seconds"]
lines = [
    "# Training cost per epoch (mortality, fold 0)",
    "",
    f"Made by `scripts/bench_models.sh {epochs}`: {epochs} epoch(s) of fold 0's 2800 training records per model, batch 64,",
    "hidden 64, 1 CPU thread, release build, models timed one after another on an otherwise idle 2-core machine.",
    "RHS evals are the ODE right-hand-side evaluations of the forward passes. `grud` runs the fused",
    "kernel; `grud_taped` is the same model recorded op by op on candle's tape (`model.fused=false`),",
    "the machinery every other model uses.",
    "",
    "| model | s / epoch | x GRU-D | x GRU-D taped | samples / s | RHS evals / epoch | peak RSS MiB |",
    "|---|---|---|---|---|---|---|",
]
taped = dict(parsed)["grud_taped"]["seconds"]
for name, r in parsed:
    s = r["seconds"] / int(epochs)
    lines.append(f"| {name} | {s:.1f} | {r['seconds'] / base:.2f} | {r['seconds'] / taped:.2f} | {r['samples_per_sec']:.0f} | {r['nfe_per_epoch']:.0f} | {r['peak_rss_mib']:.0f} |")
open(out, "w").write("\n".join(lines) + "\n")
print("\n".join(lines))
PY
