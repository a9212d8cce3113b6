#!/usr/bin/env bash
# How far blending the study's members can go above the trees (issue 24): writes the feature
# tables of the 5 folds (`odegrud features`, for the logistic-regression member and the trees)
# and runs experiments/blend_ceiling/ESTIMATE.py on them and on the committed predictions (results/runs/PROBLEM/):
# blend_ceiling (the default: every blend's best weight chosen on the test folds, an upper
# bound) or oof_stack_estimate (stacks fitted on out-of-fold predictions; LightGBM 4.7.0).
# Usage: experiments/blend_ceiling/blend_ceiling.sh [PROBLEM] [ESTIMATE]  > experiments/blend_ceiling/ESTIMATE_PROBLEM.md
# Environment: ODEGRUD (default target/release/odegrud), OUT (default /tmp/blend_ceiling: the
#   feature tables; PhysioNet data, never commit them), VENV (default .venv-blend: numpy,
#   pandas, scikit-learn, lightgbm; made on the first call), PHYSIONET_DIR (scripts/common.sh).
# Time: about a minute after the venv for blend_ceiling; oof_stack_estimate trains 3 boosters
#   per test set and task: about 2 minutes on mortality, 6 on the multi-task problem.
set -euo pipefail
cd "$(dirname "$0")/../.."
problem=${1:-mortality}
estimate=${2:-blend_ceiling}
[ -f "experiments/blend_ceiling/$estimate.py" ] || { echo "experiments/blend_ceiling/blend_ceiling.sh: no experiments/blend_ceiling/$estimate.py (blend_ceiling or oof_stack_estimate)" >&2; exit 2; }
ODEGRUD=${ODEGRUD:-target/release/odegrud}
OUT=${OUT:-/tmp/blend_ceiling}
VENV=${VENV:-.venv-blend}
source scripts/common.sh
if ! [ -x "$VENV/bin/python" ] || ! "$VENV/bin/python" -c "import numpy, pandas, sklearn, lightgbm; assert lightgbm.__version__ == '4.7.0'" 2>/dev/null; then
    python3 -m venv "$VENV"
    [ -f "$VENV/.gitignore" ] || echo '*' > "$VENV/.gitignore"
    "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check numpy pandas scikit-learn lightgbm==4.7.0 >&2
fi
mkdir -p "$OUT"
for k in 0 1 2 3 4; do
    "$ODEGRUD" features --config "configs/$problem/gbdt.yaml" --fold "$k" --out "$OUT/features-$problem-fold$k.csv" 2>/dev/null
done
"$VENV/bin/python" "experiments/blend_ceiling/$estimate.py" "$OUT" "$problem"
