#!/usr/bin/env bash
# Witnesses for the online rows (issue 36), which study.sh does not know: retrains one run
# of each committed online entry (results/online/runs/PROBLEM/ENTRY/fold0-seed0) from its
# own resolved config.yaml and compares its test predictions with the committed ones, row
# by row (the same rows, the largest probability difference) and its test AUROC.
#   same     every probability within 1e-6 of the record's: the row stays current (a
#            record without predictions.csv.gz: its test AUROC and AUPRC to 1e-9)
#   differs  otherwise: rerun the entry's 15 runs (results/PROBLEM.md names the command)
# With BASELINE_ODEGRUD set, each run is also trained by that binary and the two are
# compared with each other instead (a paired witness: for a machine whose matrix kernels
# round differently from the records' machine; give the binary the records were made with).
#
# Usage: scripts/online_witness.sh [PROBLEM/ENTRY ...]   (default: every committed entry)
# Environment: ODEGRUD (default target/release/odegrud), BASELINE_ODEGRUD, PHYSIONET_DIR,
#   OUT (default checkpoints/online_witness). Writes results/online/witnesses.tsv (a row per
#   entry; rows of entries not given are kept).
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/common.sh
ODEGRUD=${ODEGRUD:-target/release/odegrud}
OUT=${OUT:-checkpoints/online_witness}
[ -x "$ODEGRUD" ] || cargo build --release
records=results/online/runs
entries=("$@")
if [ ${#entries[@]} -eq 0 ]; then
  for d in "$records"/*/*/fold0-seed0; do entries+=("$(basename "$(dirname "$(dirname "$d")")")/$(basename "$(dirname "$d")")"); done
fi
table=results/online/witnesses.tsv
[ -f "$table" ] || printf 'entry\tagainst\twitness_commit\tagainst_commit\trows\tmax_abs_prob_diff\tauroc_against\tauroc_witness\tverdict\n' >"$table"

# train BINARY ENTRY DIR: the entry's fold0-seed0 config retrained into DIR/RUN.
train() {
  local bin=$1 entry=$2 dir=$3 cfg=$records/$2/fold0-seed0/config.yaml
  [ -f "$cfg" ] || { echo "online_witness: no $cfg (entries are PROBLEM/ENTRY under $records)" >&2; exit 2; }
  rm -rf "$dir"
  mkdir -p "$dir"
  "$bin" train --config "$cfg" --set "output.dir=$dir" >"$dir.log" 2>&1 || { echo "online_witness: training $entry failed, see $dir.log" >&2; exit 1; }
}

# run_in DIR: the one run folder train wrote in DIR (beside the data cache).
run_in() {
  local summary
  summary=$(ls "$1"/*/summary.json 2>/dev/null | head -n 1)
  [ -n "$summary" ] || { echo "online_witness: no finished run in $1" >&2; exit 1; }
  dirname "$summary"
}

for entry in "${entries[@]}"; do
  echo "online witness: $entry" >&2
  train "$ODEGRUD" "$entry" "$OUT/witness/$entry"
  witness=$(run_in "$OUT/witness/$entry")
  if [ -n "${BASELINE_ODEGRUD:-}" ]; then
    train "$BASELINE_ODEGRUD" "$entry" "$OUT/baseline/$entry"
    against=$(run_in "$OUT/baseline/$entry")
    against_name=baseline
  else
    against=$records/$entry/fold0-seed0
    against_name=record
  fi
  row=$(python3 - "$against" "$witness" <<'PY'
import csv, gzip, json, os, sys

def rows(run):
    path = os.path.join(run, "predictions.csv")
    if not (os.path.exists(path) or os.path.exists(path + ".gz")):
        return None
    f = gzip.open(path + ".gz", "rt") if os.path.exists(path + ".gz") else open(path)
    r = csv.reader(f)
    next(r)
    return {(row[0], row[2]): float(row[-1]) for row in r}

def summary(run):
    return json.load(open(os.path.join(run, "summary.json")))

def auroc(run):
    return next(iter(summary(run)["test"]["tasks"].values()))["auroc"]

def commit(run):
    return summary(run).get("git_commit", "unknown")[:7]

a, b = rows(sys.argv[1]), rows(sys.argv[2])
print(f"{commit(sys.argv[2])}\t{commit(sys.argv[1])}\t", end="")
if a is None:
    # A record without its predictions (the GRU baselines' rows): its test AUROC and AUPRC.
    task = lambda run: next(iter(summary(run)["test"]["tasks"].values()))
    same = all(abs(task(sys.argv[1])[m] - task(sys.argv[2])[m]) <= 1e-9 for m in ("auroc", "auprc"))
    print(f"{len(b)}\tnan\t{auroc(sys.argv[1]):.6f}\t{auroc(sys.argv[2]):.6f}\t{'same (AUROC and AUPRC; no committed predictions)' if same else 'differs'}")
elif a.keys() != b.keys():
    print(f"{len(b)}\tnan\t{auroc(sys.argv[1]):.6f}\t{auroc(sys.argv[2]):.6f}\tdiffers (other rows)")
else:
    diff = max(abs(a[k] - b[k]) for k in a)
    print(f"{len(a)}\t{diff:.2e}\t{auroc(sys.argv[1]):.6f}\t{auroc(sys.argv[2]):.6f}\t{'same' if diff <= 1e-6 else 'differs'}")
PY
)
  line="$entry	$against_name	$row"
  echo "$line" >&2
  grep -v "^$entry	" "$table" >"$table.tmp" || true
  echo "$line" >>"$table.tmp"
  mv "$table.tmp" "$table"
done
