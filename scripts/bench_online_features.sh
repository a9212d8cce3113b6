#!/usr/bin/env bash
# What the online tree features cost (issue 36): the feature matrix of STAYS synthetic
# set-a-like stays (37 series + 4 statics, hourly bins over 48 h, about 15% of the hour x
# series cells observed) at 48 hourly label times, computed by
# examples/bench_online_features.rs (release build) in chunks of CHUNK stays over THREADS
# threads; features only, not boosting. Writes results/bench/online_features.md.
#
# Usage: scripts/bench_online_features.sh [STAYS] [CHUNK] [THREADS]   (defaults 100000 5000 2)
# Environment: CARGO_TARGET_DIR (default target)
set -euo pipefail
cd "$(dirname "$0")/.."
stays=${1:-100000}
chunk=${2:-5000}
threads=${3:-2}
target=${CARGO_TARGET_DIR:-target}
cargo build --release --example bench_online_features >&2
line=$("$target/release/examples/bench_online_features" --stays "$stays" --chunk "$chunk" --threads "$threads")
echo "$line" >&2
mkdir -p results/bench
python3 - "$line" "$stays" "$chunk" "$threads" "$(git rev-parse --short HEAD)" "$(nproc)" \
  "$(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ *//')" >results/bench/online_features.md <<'PY'
import json, sys
line, stays, chunk, threads, commit, nproc, cpu = sys.argv[1:]
r = json.loads(line)
print("# Online tree features: one pass per stay\n")
print(f"Made by `scripts/bench_online_features.sh {stays} {chunk} {threads}` at {commit} on a machine of {nproc} cores")
print(f"({cpu}), shared with other work; release build of examples/bench_online_features.rs.\n")
print(f"The stays: {r['stays']} synthetic set-a-like stays, 37 series channels and 4 statics (observed at 0 h),")
print(f"{r['hours']} hourly bins, series channel c observed in a bin with probability 0.15 x w_c (w spread")
print(f"evenly over [0.1, 1.9]): {100 * r['observed_share']:.1f}% of the hour x series cells observed,")
print(f"{r['steps_per_stay']:.1f} steps per stay. Labels at hours 1..{r['label_times']} of every stay. Features of")
print("src/models/gbdt/online_features.rs (12 per series channel, 1 per static, `label_hours`).\n")
print("| what | value |")
print("|---|---|")
rows = [
    ("rows (label times)", f"{r['rows']:,}"),
    ("columns", r["columns"]),
    ("full matrix (f32)", f"{r['full_matrix_gib']:.2f} GiB: not held at once; computed in chunks of {r['chunk_stays']} stays ({r['chunk_mib']:.0f} MiB, one buffer reused)"),
    ("threads", r["threads"]),
    ("feature seconds (wall)", f"{r['feature_seconds']:.2f}"),
    ("rows per second", f"{r['rows_per_second']:,.0f}"),
    ("generating the stays (s, not in the above)", f"{r['generate_seconds']:.2f}"),
    ("reading each chunk back once (s, not in the above)", f"{r['read_back_seconds']:.2f}"),
    ("missing (NaN) share of the values", f"{r['missing_share']:.3f}"),
    ("peak RSS of the process (MiB)", f"{r['peak_rss_mib']:.0f}"),
]
for k, v in rows:
    print(f"| {k} | {v} |")
verdict = "under" if r["feature_seconds"] < 60 else "over"
print(f"\nTarget: under 60 s on 2 cores; {r['feature_seconds']:.1f} s is {verdict} it. Peak memory is the stays")
print("(the sparse sequences) plus one chunk's buffer, not the full matrix.")
PY
cat results/bench/online_features.md
