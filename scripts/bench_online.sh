#!/usr/bin/env bash
# What one pass per stay costs and saves (issue 36): GRU-D's training epoch on aki_online
# (a prediction at every hour from one pass), on the same label rows with each row its own
# window (`bench-train --as-windows`: how a stay-level model takes per-time labels, one
# window per MEDS label row), and the stay-level epoch on mortality; interleaved, ROUNDS
# times, in one run; fold 0's training split, hourly grid, hidden 64, batch 64, 1 thread.
# Writes results/bench/online_epoch.md.
#
# Usage: scripts/bench_online.sh [EPOCHS] [ROUNDS]      (defaults 2 and 3)
# Environment: PHYSIONET_DIR, ODEGRUD (default target/release/odegrud, built if missing)
set -euo pipefail
cd "$(dirname "$0")/.."
epochs=${1:-2}
rounds=${2:-3}
source scripts/common.sh
ODEGRUD=${ODEGRUD:-target/release/odegrud}
[ -x "$ODEGRUD" ] || cargo build --release
"$ODEGRUD" train --prepare-only --config configs/mortality/grud.yaml >/dev/null
lines=$(mktemp)
trap 'rm -f "$lines"' EXIT
for r in $(seq "$rounds"); do
  for variant in stay online windows; do
    case $variant in
      stay) args=(--config configs/mortality/grud.yaml) ;;
      online) args=(--config configs/aki_online/grud.yaml) ;;
      windows) args=(--config configs/aki_online/grud.yaml --as-windows) ;;
    esac
    echo "round $r: $variant" >&2
    line=$("$ODEGRUD" bench-train "${args[@]}" --epochs "$epochs" 2>/dev/null | tail -n 1)
    echo "$variant $line" >>"$lines"
  done
done
mkdir -p results/bench
python3 - "$lines" "$epochs" "$rounds" "$(git rev-parse --short HEAD)" "$("$ODEGRUD" --version)" >results/bench/online_epoch.md <<'PY'
import json, statistics, sys
path, epochs, rounds, commit, version = sys.argv[1:]
runs = {}
for line in open(path):
    variant, js = line.split(" ", 1)
    runs.setdefault(variant, []).append(json.loads(js))
def epoch_s(r):
    return r["seconds"] / r["epochs"]
med = {v: statistics.median(epoch_s(r) for r in rs) for v, rs in runs.items()}
print("# GRU-D: one online pass per stay against one window per label row\n")
print(f"Made by `scripts/bench_online.sh {epochs} {rounds}` at {commit} ({version}, release build, 1 thread):")
print(f"{rounds} interleaved rounds of {epochs} training epochs each on fold 0's training split (hourly grid,")
print("hidden 64, batch 64); the median epoch. `stay`: the stay-level epoch (mortality, every training")
print("stay); `online`: aki_online, each stay once with a prediction at every label hour; `windows`: the")
print("same label rows, each its own window (the window that ends at its hour), as a stay-level model")
print("takes per-time labels.\n")
print("| variant | training stays | label rows | s / epoch (median) | min | max | peak RSS MiB | x stay-level | x online |")
print("|---|---|---|---|---|---|---|---|---|")
for v in ["stay", "online", "windows"]:
    rs = runs[v]
    xs = [epoch_s(r) for r in rs]
    print(f"| {v} | {rs[0]['n_train']} | {rs[0]['label_rows']} | {med[v]:.2f} | {min(xs):.2f} | {max(xs):.2f} | "
          f"{max(r['peak_rss_mib'] for r in rs):.0f} | {med[v] / med['stay']:.2f} | {med[v] / med['online']:.2f} |")
per_stay = {v: med[v] / runs[v][0]["n_train"] for v in med}
print(f"\nPer training stay, the online epoch costs {per_stay['online'] / per_stay['stay']:.2f}x the stay-level one "
      f"(target: at most 1.2x); the windows cost {med['windows'] / med['online']:.1f}x the online pass for the same labels.")
PY
cat results/bench/online_epoch.md
