#!/usr/bin/env bash
# Writes the study (scripts/study_lib.sh) as a Slurm job array: one run per task, the
# pending runs only (finished ones are skipped now, and again by each task), each task
# running `scripts/study.sh --run LINE` (continues an interrupted run). Prepare the data
# caches once first (`scripts/study.sh --prepare`, so that tasks do not race to write
# them), then submit with `sbatch DIR/study.sbatch`; afterwards `scripts/study.sh` (with nothing left to train)
# collects the runs and rebuilds the tables. After a code change, run the witnesses first
# (`scripts/study.sh --witness`, one run per stale entry, locally or in one job): the
# entries they vouch for drop out of the array.
#
# Usage: scripts/study_slurm.sh DIR [SBATCH OPTION...]   writes DIR/runs.txt and DIR/study.sbatch
# Environment: as scripts/study.sh (OUT, ODEGRUD, STUDY_*).
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/study_lib.sh
[ $# -ge 1 ] || { sed -n '2,12p' "$0" >&2; exit 2; }
dir=$1; shift
OUT=${OUT:-checkpoints/study}
RECORDS=${RECORDS:-results/runs}
mkdir -p "$dir"
study_pending_runs "$OUT" "$RECORDS" >"$dir/runs.txt"
n=$(grep -c . "$dir/runs.txt" || true)
witnesses=$(study_witness_runs "$RECORDS" "$(cat "$dir/runs.txt")" | grep -c . || true)
[ "$witnesses" -eq 0 ] || echo "note: $witnesses stale entries have no witness yet: scripts/study.sh --witness first may leave far fewer than $n runs to train" >&2
{
  echo "#!/usr/bin/env bash"
  echo "#SBATCH --job-name=odegrud-study"
  echo "#SBATCH --array=1-${n}"
  echo "#SBATCH --cpus-per-task=1"
  echo "#SBATCH --time=04:00:00"
  for opt in "$@"; do echo "#SBATCH $opt"; done
  echo "set -euo pipefail"
  printf 'cd %q\n' "$(pwd)"
  printf 'export OUT=%q ODEGRUD=%q\n' "$OUT" "${ODEGRUD:-target/release/odegrud}"
  printf 'line=$(sed -n "${SLURM_ARRAY_TASK_ID}p" %q)\n' "$(cd "$dir" && pwd)/runs.txt"
  echo 'exec scripts/study.sh --run $line'
} >"$dir/study.sbatch"
echo "wrote $dir/study.sbatch ($n tasks) and $dir/runs.txt; run scripts/study.sh --prepare before sbatch" >&2
