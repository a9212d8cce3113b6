#!/usr/bin/env bash
# aki_online's labels against an independent reimplementation from the raw set-a files
# (scripts/check_aki_labels.py): writes results/online/aki_labels_check.md.
# Usage: scripts/check_aki_labels.sh     (reads PHYSIONET_DIR; ODEGRUD=target/release/odegrud)
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/common.sh
ODEGRUD=${ODEGRUD:-target/release/odegrud}
[ -x "$ODEGRUD" ] || cargo build --release
labels=$(mktemp --suffix=.csv)
trap 'rm -f "$labels"' EXIT
counts=$("$ODEGRUD" labels --config configs/aki_online/grud.yaml --out "$labels" 2>/dev/null)
check=$(python3 scripts/check_aki_labels.py "$PHYSIONET_DIR/set-a.tar.gz" "$labels")
commit=$(git rev-parse --short HEAD)
mkdir -p results/online
{
  echo "# aki_online labels: odegrud against an independent reimplementation"
  echo
  echo "Made by \`scripts/check_aki_labels.sh\` at $commit (the labels by \`odegrud labels --config configs/aki_online/grud.yaml\`,"
  echo "the check by \`scripts/check_aki_labels.py\` from set-a.tar.gz alone; definition: docs/online.md)."
  echo
  echo "odegrud's counts:"
  echo
  echo '```json'
  echo "$counts"
  echo '```'
  echo
  echo "The reimplementation:"
  echo
  echo '```'
  echo "$check"
  echo '```'
} > results/online/aki_labels_check.md
echo "wrote results/online/aki_labels_check.md" >&2
