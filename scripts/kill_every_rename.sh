#!/usr/bin/env bash
# Kills `odegrud train` with SIGKILL at each of its renames in turn (strace fault
# injection), continues every killed run (`--resume`, or afresh if it died before its
# first checkpoint) and checks that each ends exactly like an uninterrupted run: the same
# metrics.jsonl (timings aside), bit-identical last/ weights, no temporary files and no
# lock left. Synthetic data (300 records), about 30 s. Needs strace and python3.
#
# Usage: scripts/kill_every_rename.sh [BINARY]   (default target/debug/odegrud)
set -euo pipefail
cd "$(dirname "$0")/.."
B=$(realpath "${1:-target/debug/odegrud}")
command -v strace >/dev/null || { echo "strace is not installed" >&2; exit 2; }
W=$(mktemp -d)
trap 'rm -rf "$W"' EXIT
cd "$W"
python3 - <<'PY'
import os, random
random.seed(1)
os.makedirs("set-x")
rows = ["RecordID,SAPS-I,SOFA,Length_of_stay,Survival,In-hospital_death"]
for i in range(300):
    rid, dead = 200000 + i, random.random() < 0.3
    text = f"Time,Parameter,Value\n00:00,RecordID,{rid}\n00:00,Age,50\n"
    for h in range(20):
        text += f"{h:02}:{random.randrange(60):02},HR,{int(75 + (25 if dead else 0) + random.gauss(0, 10))}\n"
    open(f"set-x/{rid}.txt", "w").write(text)
    rows.append(f"{rid},10,3,5,-1,{int(dead)}")
open("Outcomes-x.txt", "w").write("\n".join(rows) + "\n")
open("c.yaml", "w").write("data:\n  set: x\n  problem: mortality\nmodel:\n  kind: grud\n  hidden: 8\n"
                          "optimizer:\n  lr: 0.01\ntraining:\n  epochs: 4\n  batch_size: 16\noutput:\n  dir: runs\n")
PY
D=(--records set-x --outcomes Outcomes-x.txt)
train() { "$B" train --config c.yaml --set "output.run_name=$1" "${D[@]}" "${@:2}" >/dev/null; }
strip() {
  python3 -c '
import json, sys
for line in open(sys.argv[1]):
    r = json.loads(line)
    for k in ("seconds", "train_samples_per_sec", "peak_rss_mib"):
        r.pop(k)
    print(json.dumps(r, sort_keys=True))' "$1"
}
train full 2>/dev/null
strip runs/full/metrics.jsonl >full.metrics
want=$(sha256sum <runs/full/last/weights.safetensors)
renames="rename,renameat,renameat2"
total=$(strace -f -qq -e trace=$renames "$B" train --config c.yaml --set output.run_name=count "${D[@]}" 2>&1 >/dev/null | grep -c rename)
echo "renames in one run: $total"
bad=0
for n in $(seq 1 "$total"); do
  r=k$n
  # In a child shell, so that its "Killed" notice goes to /dev/null too.
  bash -c 'strace -f -qq -o /dev/null -e trace="$1" -e inject="$1":signal=KILL:when="$2" "${@:3}" >/dev/null 2>&1; exit $?' \
    _ "$renames" "$n" "$B" train --config c.yaml --set output.run_name=$r "${D[@]}" 2>/dev/null || true
  mode=()
  if [ -e runs/$r/last/state.json ] || [ -e runs/$r/last.old/state.json ]; then mode=(--resume); fi
  if ! train "$r" "${mode[@]}" 2>err.txt; then echo "kill at rename $n: continuing failed: $(tail -n1 err.txt)"; bad=1; continue; fi
  strip runs/$r/metrics.jsonl | cmp -s - full.metrics || { echo "kill at rename $n: metrics.jsonl differs"; bad=1; }
  [ "$(sha256sum <runs/$r/last/weights.safetensors)" = "$want" ] || { echo "kill at rename $n: weights differ"; bad=1; }
  left=$(ls -a runs/$r | grep -E 'tmp|train\.lock|\.old$' | tr '\n' ' ' || true)
  [ -z "$left" ] || { echo "kill at rename $n: left behind: $left"; bad=1; }
done
if [ $bad = 0 ]; then echo "all $total kill points: same result as the uninterrupted run"; fi
exit $bad
