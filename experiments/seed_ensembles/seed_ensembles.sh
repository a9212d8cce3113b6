#!/usr/bin/env bash
# Seed ensembles from the study's run folders (issue 24's "ensembles as artifacts"): for each
# fold, `odegrud evaluate` of each seed's run alone and of all its seeds together (`--run A
# --run B --run C`: the mean of their probabilities) on the fold's test records, as a table.
# Usage: experiments/seed_ensembles/seed_ensembles.sh PROBLEM ENTRY [RUNS] > experiments/seed_ensembles/seed_ensembles_PROBLEM_ENTRY.md
#   RUNS: the study's OUT (default checkpoints/study), which holds PROBLEM-ENTRY-fold<k>-seed<s>/
#   with their best/ checkpoints (the committed records keep predictions only).
# Environment: ODEGRUD (default target/release/odegrud), FOLDS (default "0 1 2 3 4"),
#   SEEDS (default "0 1 2"), PHYSIONET_DIR (scripts/common.sh). Time: seconds a fold.
set -euo pipefail
cd "$(dirname "$0")/../.."
problem=${1:?usage: experiments/seed_ensembles/seed_ensembles.sh PROBLEM ENTRY [RUNS]}
entry=${2:?usage: experiments/seed_ensembles/seed_ensembles.sh PROBLEM ENTRY [RUNS]}
runs=${3:-checkpoints/study}
ODEGRUD=${ODEGRUD:-target/release/odegrud}
FOLDS=${FOLDS:-0 1 2 3 4}
SEEDS=${SEEDS:-0 1 2}
source scripts/common.sh
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
for fold in $FOLDS; do
    members=()
    for seed in $SEEDS; do
        run="$runs/$problem-$entry-fold$fold-seed$seed"
        [ -f "$run/summary.json" ] || { echo "seed_ensembles: $run is not a finished run" >&2; exit 1; }
        "$ODEGRUD" evaluate --run "$run" --bootstrap 20 --json >"$tmp/fold$fold-seed$seed.json"
        members+=(--run "$run")
    done
    "$ODEGRUD" evaluate "${members[@]}" --bootstrap 20 --json >"$tmp/fold$fold-ensemble.json"
    cp "$run/summary.json" "$tmp/fold$fold-summary.json"
done
here="$(git rev-parse --short HEAD)$( [ -n "$(git status --porcelain --untracked-files=no)" ] && echo ' (uncommitted changes)' || true)"
python3 - "$tmp" "$problem" "$entry" "$FOLDS" "$SEEDS" "$here" <<'PY'
import json, statistics, sys
tmp, problem, entry, folds, seeds, version = sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4].split(), sys.argv[5].split(), sys.argv[6]
load = lambda name: json.load(open(f"{tmp}/{name}.json"))
commit = {load(f"fold{f}-summary")["git_commit"][:7] for f in folds}
print(f"# Seed ensembles of {entry}, {problem} (experiments/seed_ensembles/seed_ensembles.sh)\n")
print(f"Runs trained at {', '.join(sorted(commit))}, scored at {version}. Test AUROC (the mean over tasks) of each")
print("seed's run alone and of the ensemble of the fold's seeds (`odegrud evaluate --run A --run B --run C`:")
print("the mean of their probabilities), on the fold's test records.\n")
print("| fold | " + " | ".join(f"seed {s}" for s in seeds) + " | mean of the seeds | ensemble | ensemble − mean |")
print("|---" * (len(seeds) + 4) + "|")
gains, means, ens = [], [], []
for f in folds:
    single = [load(f"fold{f}-seed{s}")["auroc"] for s in seeds]
    e = load(f"fold{f}-ensemble")["auroc"]
    m = statistics.mean(single)
    gains.append(e - m); means.append(m); ens.append(e)
    print(f"| {f} | " + " | ".join(f"{a:.4f}" for a in single) + f" | {m:.4f} | {e:.4f} | {e - m:+.4f} |")
print(f"| mean | " + " | ".join("" for _ in seeds) + f" | {statistics.mean(means):.4f} | {statistics.mean(ens):.4f} | {statistics.mean(gains):+.4f} |")
print(f"\nThe ensemble is above its seeds' mean on {sum(g > 0 for g in gains)} of {len(gains)} folds.")
PY
