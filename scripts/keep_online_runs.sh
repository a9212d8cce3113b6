#!/usr/bin/env bash
# Keeps the small files of finished online runs in the repository, so that their tables and
# pairings can be rebuilt after the run folders are gone: from RUNS/<problem>-<entry>-fold<k>-seed<s>/
# the summary.json and config.yaml, and (with --predictions) predictions.csv gzipped, into
# results/online/runs/<problem>/<entry>/fold<k>-seed<s>/ (what check_online_hour48.py and
# experiments/online_trees read). A run without summary.json (unfinished) is skipped, and said.
#
# Usage: scripts/keep_online_runs.sh [--predictions] PROBLEM ENTRY... 
# Environment: RUNS (default checkpoints)
set -euo pipefail
cd "$(dirname "$0")/.."
predictions=
if [ "${1:-}" = --predictions ]; then predictions=1; shift; fi
[ $# -ge 2 ] || { echo "usage: scripts/keep_online_runs.sh [--predictions] PROBLEM ENTRY..." >&2; exit 2; }
problem=$1; shift
RUNS=${RUNS:-checkpoints}
for entry in "$@"; do
  kept=0
  for run in "$RUNS/$problem-$entry"-fold*-seed*; do
    [ -d "$run" ] || continue
    if [ ! -f "$run/summary.json" ]; then
      echo "skip $run: no summary.json (unfinished)" >&2
      continue
    fi
    name=${run##*/$problem-$entry-}
    dest="results/online/runs/$problem/$entry/$name"
    mkdir -p "$dest"
    cp "$run/summary.json" "$run/config.yaml" "$dest/"
    if [ -n "$predictions" ]; then
      gzip -9n <"$run/predictions.csv" >"$dest/predictions.csv.gz.tmp" && mv "$dest/predictions.csv.gz.tmp" "$dest/predictions.csv.gz"
    fi
    kept=$((kept + 1))
  done
  echo "$problem $entry: kept $kept runs in results/online/runs/$problem/$entry/" >&2
done
