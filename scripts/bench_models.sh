#!/usr/bin/env bash
# Training cost of one epoch per model (mortality, fold 0's 2800 training records,
# batch 64, hidden 64, 1 thread, release build), one model after another in one run,
# written to results/cost_per_epoch.md: seconds, the ratio to the fused GRU-D of the
# same run, samples/s, right-hand-side evaluations of the forward passes, peak RSS.
# Also GRU-D, ODE-GRU-D and ODE-RNN at 1-minute resolution. Run it on an otherwise
# idle machine; the ratios are what compares across machines.
#
# The machine's speed drifts (a shared VM: the same GRU-D epoch took 0.65 s and 0.93 s a
# minute apart), so the whole list runs ROUNDS times, round-robin, and each model's row is
# its fastest round (other work only ever adds time), with the median beside it; the
# ratios are of the fastest rounds.
#
# Usage: scripts/bench_models.sh [EPOCHS] [ROUNDS]   (defaults 1 and 3)
set -euo pipefail
cd "$(dirname "$0")/.."
epochs=${1:-1}
rounds=${2:-3}
source scripts/common.sh
cargo build --release --quiet
out=results/cost_per_epoch.md
mkdir -p results
rows=()
bench() { # NAME CONFIG [--set ...]
  local name=$1 cfg=$2
  shift 2
  echo "timing $name ($cfg $*)" >&2
  rows+=("$name $(target/release/odegrud bench-train --config "$cfg" --epochs "$epochs" "$@" 2>/dev/null | tail -n 1)")
}
for round in $(seq "$rounds"); do
echo "round $round of $rounds" >&2
for m in grud gru_mean gru_forward gru_simple ode_grud ext_ode_grud ode_rnn latent_ode_rnn latent_ode_ode latent_ode_poisson; do
  bench "$m" "configs/mortality/$m.yaml"
done
for m in ode_grud_unit ode_grud_dopri5; do
  bench "$m" "configs/mortality/ablations/$m.yaml"
done
# The same models recorded op by op on candle's tape, for comparison.
bench grud_taped configs/mortality/grud.yaml --set model.fused=false
bench ode_grud_taped configs/mortality/ode_grud.yaml --set model.fused=false
# 1-minute resolution (the raw observation times).
for m in grud ode_grud ode_rnn; do
  bench "${m}@1min" "configs/mortality/$m.yaml" --set data.resolution_minutes=1
done
done
python3 - "$out" "$epochs" "$rounds" "$(git rev-parse --short HEAD)$(git diff --quiet HEAD -- src || echo '-dirty')" "${rows[@]}" <<'PY'
import json, sys
import statistics
out, epochs, rounds, commit, rows = sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4], sys.argv[5:]
runs = {}
for r in rows:
    name, js = r.split(" ", 1)
    runs.setdefault(name, []).append(json.loads(js))
# A model's row is its fastest round (its other figures go with it); the median beside it.
parsed = [(name, min(rs, key=lambda r: r["seconds"])) for name, rs in runs.items()]
median = {name: statistics.median(r["seconds"] for r in rs) for name, rs in runs.items()}
by = dict(parsed)
# issue 15's targets: per-epoch time relative to the fused GRU-D, hourly grid, rk4.
targets = {"ode_grud": 2.5, "ode_rnn": 2.5, "latent_ode_rnn": 3.5, "latent_ode_ode": 3.5,
           "latent_ode_poisson": 3.5, "ext_ode_grud": 3.5}
lines = [
    "# Training cost per epoch (mortality, fold 0)",
    "",
    f"Made by `scripts/bench_models.sh {epochs} {rounds}` at commit {commit}: {epochs} epoch(s) of fold 0's 2800",
    "training records per model, batch 64, hidden 64, 1 CPU thread, release build, models timed one after",
    f"another in one run, the whole list {rounds} times round-robin; each row is the model's fastest round",
    "(the median round beside it). `x GRU-D` is that time over the fused GRU-D's fastest (at 1-minute",
    "resolution, over GRU-D's at 1 minute). RHS evals are the ODE right-hand-side evaluations of the forward",
    "passes. `_taped` rows record every op on candle's tape (`model.fused=false`), the reference the fused",
    "kernels are tested against. Fixed-step ODE models use the shipped step policy (max_step 1 h for the",
    "ODE-GRU-D models, 12 h for ODE-RNN and the Latent ODE). GEMM GFLOP is the arithmetic of the fused",
    "kernels' matrix products per epoch (2 m n k each, `gemm_gflop_per_epoch`; the taped rows' candle products",
    "are not counted), and GFLOP/s that over the epoch's seconds: where a model's rate is below GRU-D's, the",
    "rest of its time is per-op overhead and small products rather than arithmetic.",
    "",
    "| model | s / epoch | median | x GRU-D | target | samples / s | RHS evals / epoch | GEMM GFLOP | GFLOP/s | peak RSS MiB |",
    "|---|---|---|---|---|---|---|---|---|---|",
]
for name, r in parsed:
    base = by["grud@1min"] if name.endswith("@1min") else by["grud"]
    ratio = r["seconds"] / base["seconds"]
    t = targets.get(name)
    verdict = "" if t is None else (f"<= {t}: met" if ratio <= t else f"<= {t}: NOT met")
    s = r["seconds"] / int(epochs)
    lines.append(f"| {name} | {s:.2f} | {median[name] / int(epochs):.2f} | {ratio:.2f} | {verdict} | {r['samples_per_sec']:.0f} | {r['nfe_per_epoch']:.0f} | {r['gemm_gflop_per_epoch']:.1f} | {r['gemm_gflop_per_epoch'] / s:.1f} | {r['peak_rss_mib']:.0f} |")
lines += [
    "",
    "The Latent ODE paper's PyTorch code trained ODE-RNN at about 4 samples/s on this kind of machine at",
    "1-minute quantisation (827 s for a 3200-record epoch); compare the `ode_rnn@1min` row.",
]
open(out, "w").write("\n".join(lines) + "\n")
print("\n".join(lines))
PY
