#!/usr/bin/env bash
# Short training runs that show the ODE models train (issue 15): fold 0 of mortality,
# EPOCHS epochs (default 12, patience 10), seed 0, one model after another, into
# OUT (default /tmp/odegrud-short-runs), then experiments/short_runs/ode_short_runs.md with the commit,
# epochs, best validation AUROC, test AUROC and seconds per epoch. Not the results
# tables: one fold, one seed, a short budget.
#
# Usage: experiments/short_runs/short_runs.sh [EPOCHS] [MODEL ...]   (default: grud and every ODE model)
set -euo pipefail
cd "$(dirname "$0")/../.."
source scripts/common.sh
epochs=${1:-12}
shift || true
models=("$@")
[ ${#models[@]} -gt 0 ] || models=(grud ode_grud ext_ode_grud ode_rnn latent_ode_rnn latent_ode_ode latent_ode_poisson)
out=${OUT:-/tmp/odegrud-short-runs}
commit="$(git rev-parse --short HEAD)$(git diff --quiet HEAD -- src configs || echo '-dirty')"
cargo build --release --quiet
rm -rf "$out"
mkdir -p "$out"
for m in "${models[@]}"; do
  echo "training $m" >&2
  target/release/odegrud train --config "configs/mortality/$m.yaml" --set "training.epochs=$epochs" --out "$out" >"$out/$m.log" 2>&1
done
python3 - "$out" "$epochs" "$commit" "${models[@]}" <<'PY'
import glob, json, sys
out, epochs, commit, models = sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4:]
lines = [
    "# Short training runs of the ODE models (fold 0, mortality)",
    "",
    f"Made by `experiments/short_runs/short_runs.sh {epochs}` at commit {commit}: fold 0 of set-a, seed 0, at most {epochs} epochs",
    "(patience 10), release build, one model after another on the 2-core machine (shared with other work, so",
    "the seconds are noisy). One fold and one seed: these show that the models train, not how they compare",
    "(the study of issue 11 does that).",
    "",
    "| model | epochs run | best epoch | best val AUROC | test AUROC | test AUPRC | s / epoch |",
    "|---|---|---|---|---|---|---|",
]
for m in models:
    [path] = glob.glob(f"{out}/mortality-{m}-fold0*/summary.json")
    s = json.load(open(path))
    t = s["test"]
    auroc = t.get("auroc", t.get("mean_auroc"))
    auprc = t.get("auprc", t.get("mean_auprc"))
    lines.append(f"| {m} | {s['epochs_run']} | {s['best_epoch']} | {s['best_val_auroc']:.4f} | {auroc:.4f} | {auprc:.4f} | {s['mean_epoch_seconds']:.1f} |")
open("experiments/short_runs/ode_short_runs.md", "w").write("\n".join(lines) + "\n")
print("\n".join(lines))
PY
