#!/usr/bin/env bash
# A smoke run of the whole study pipeline on a tiny budget, into a scratch folder (never
# into results/): 2 models (grud, gru_mean) x folds 0 and 1 x seed 0 on mortality, 1 epoch
# of 3 batches each -> collect -> tables -> paired -> pooled -> --check. Its numbers mean
# nothing; it shows the pipeline runs end to end (about a minute after the release build).
#
# Usage: scripts/study_smoke.sh [DIR]     (default /tmp/odegrud-study-smoke)
set -euo pipefail
cd "$(dirname "$0")/.."
dir=${1:-/tmp/odegrud-study-smoke}
rm -rf "$dir"
export OUT=$dir/checkpoints RECORDS=$dir/runs TABLES=$dir/study
export STUDY_PARTS=main STUDY_PROBLEMS=mortality STUDY_MODELS="grud gru_mean" STUDY_FOLDS="0 1" STUDY_SEEDS=0
export STUDY_EPOCHS=1 STUDY_EXTRA_SETS=training.max_batches_per_epoch=3
scripts/study.sh
echo "--- a second call trains nothing (every run finished):" >&2
[ -z "$(scripts/study.sh --list)" ]
scripts/study.sh
cat "$TABLES/mortality.md"
echo "--- the tables match their records; --check also needs a clean commit equal to HEAD:" >&2
"${ODEGRUD:-target/release/odegrud}" study-tables --check --runs "$RECORDS" --out "$TABLES"
