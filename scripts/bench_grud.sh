#!/usr/bin/env bash
# GRU-D training throughput, odegrud against PyPOTS's GRU-D (PyTorch, CPU), side by
# side in one run on the same prepared tensors: fold 0's training split of set-a,
# hourly grid, hidden 64, batch 64, the same number of epochs and CPU threads.
#
# Usage: scripts/bench_grud.sh [EPOCHS] [THREADS]      (defaults 2 and 1)
# Environment: PHYSIONET_DIR (default ../shared/data/physionet2012),
#              VENV (default .venv-bench; created by scripts/bench_pypots_setup.sh if missing)
set -euo pipefail
cd "$(dirname "$0")/.."
epochs=${1:-2}
threads=${2:-1}
VENV=${VENV:-.venv-bench}
source scripts/common.sh
cargo build --release --quiet
bin=target/release/odegrud
cache=checkpoints/cache/set-a-60min-split0.h5
mkdir -p checkpoints/cache
"$bin" prepare --out "$cache" >/dev/null
[ -x "$VENV/bin/python" ] || scripts/bench_pypots_setup.sh "$VENV"

echo "odegrud GRU-D (release build, $threads thread(s), $epochs epochs)..." >&2
ours=$("$bin" bench-train --config configs/mortality/grud.yaml --epochs "$epochs" --set "training.threads=$threads" | tail -n 1)
echo "PyPOTS GRU-D (PyTorch CPU, $threads thread(s), $epochs epochs)..." >&2
theirs=$("$VENV/bin/python" scripts/bench_pypots.py --h5 "$cache" --fold 0 --epochs "$epochs" --batch 64 --hidden 64 --threads "$threads" | tail -n 1)
echo "$ours"
echo "$theirs"
python3 - "$ours" "$theirs" <<'PY'
import json, sys
a, b = json.loads(sys.argv[1]), json.loads(sys.argv[2])
print(f"odegrud {a['samples_per_sec']:.0f} samples/s, PyPOTS {b['samples_per_sec']:.0f} samples/s: "
      f"ratio {a['samples_per_sec'] / b['samples_per_sec']:.2f}x")
PY
