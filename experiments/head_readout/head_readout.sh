#!/usr/bin/env bash
# Does GRU-D close on the trees when its head sees the whole window? (issue 24: the trees'
# lead on mortality comes from admission values and extremes beside the last values,
# docs/gbdt.md.) experiments/stack_variant/stack_variant.sh with model.neural.readout=READOUT (pooled: the head
# reads the last state, the mean and the maximum of GRU-D's states; summary: the last state
# beside the window's summary statistics of the input): 5 folds x 3 seeds at the study's
# budget, paired with the committed grud, stack_grud and gbdt records.
# Usage: experiments/head_readout/head_readout.sh READOUT [PROBLEM] > experiments/head_readout/READOUT_readout_PROBLEM.md
# Environment: as experiments/stack_variant/stack_variant.sh; OUT defaults to /tmp/READOUT_readout.
set -euo pipefail
cd "$(dirname "$0")/../.."
readout=${1:?usage: experiments/head_readout/head_readout.sh pooled|summary [PROBLEM]}
problem=${2:-mortality}
OUT=${OUT:-/tmp/${readout}_readout} exec experiments/stack_variant/stack_variant.sh "readout_$readout" "$problem" "model.neural.readout=$readout"
