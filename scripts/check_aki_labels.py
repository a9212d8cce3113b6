#!/usr/bin/env python3
"""aki_online's labels recomputed from the raw set-a files, independently of odegrud.

Reads set-a.tar.gz and the label rows `odegrud labels --config configs/aki_online/grud.yaml
--out FILE` wrote, rebuilds every stay's rows from docs/online.md's definition (hourly bins,
a channel's values averaged within its bin, odegrud's plausibility ranges for the three
channels) and prints how many stays agree, with the onsets by criterion.

Usage: check_aki_labels.py SET_A_TAR_GZ LABELS_CSV
"""
import collections
import csv
import math
import sys
import tarfile

RANGES = {"Creatinine": (0.0, 40.0), "Urine": (0.0, 20000.0), "Weight": (20.0, 300.0)}
HOURS = range(1, 49)
HORIZON = 6


def hourly_means(text):
    """(record id, {(channel, hour): mean of the hour's plausible values}, urine hours with several entries)."""
    bins, rid = collections.defaultdict(list), None
    for line in text.splitlines()[1:]:
        time, name, value = line.split(",")
        value = float(value)
        if name == "RecordID":
            rid = int(value)
        elif name in RANGES and RANGES[name][0] <= value <= RANGES[name][1]:
            hh, mm = map(int, time.split(":"))
            bins[(name, (hh * 60 + mm) // 60)].append(value)
    several = sum(1 for (name, _), v in bins.items() if name == "Urine" and len(v) > 1)
    return rid, {k: sum(v) / len(v) for k, v in bins.items()}, several


def creatinine_onset(values):
    """End of the hour of the first value >= 0.3 above the 48-h minimum or >= 1.5x the earlier minimum."""
    for i, (h, v) in enumerate(values):
        earlier = [x for _, x in values[:i]]
        in_48h = [x for s, x in values[:i] if h - s <= 48]
        # The tolerances make the comparisons inclusive at f32's rounding (0.3 >= 1.5 x 0.2).
        if (in_48h and v - min(in_48h) >= 0.3 - 1e-6) or (earlier and v >= 1.5 * min(earlier) - 1e-9):
            return h + 1
    return math.inf


def urine_onset(per_hour, weight):
    """End of the sixth of six consecutive charted hours whose total is below 0.5 mL/kg/h."""
    for h in sorted(per_hour):
        window = [per_hour.get(k) for k in range(h - 5, h + 1)]
        if all(x is not None for x in window) and sum(window) < 0.5 * weight * 6:
            return h + 1
    return math.inf


def main(tar_path, labels_path):
    theirs = collections.defaultdict(list)
    for row in csv.DictReader(open(labels_path)):
        theirs[int(row["record_id"])].append((float(row["time"]), float(row["label_aki_onset_6h"])))
    stays, agree, kinds = 0, 0, collections.Counter()
    urine_hours, several_hours, stays_several = 0, 0, 0
    with tarfile.open(tar_path) as tar:
        for member in tar:
            if not (member.isfile() and member.name.endswith(".txt")):
                continue
            rid, means, several = hourly_means(tar.extractfile(member).read().decode())
            stays += 1
            urine_hours += sum(1 for name, _ in means if name == "Urine")
            several_hours += several
            stays_several += several > 0
            creatinine = sorted((h, v) for (name, h), v in means.items() if name == "Creatinine")
            urine = {h: v for (name, h), v in means.items() if name == "Urine"}
            weights = [v for (name, h), v in sorted(means.items(), key=lambda kv: kv[0][1]) if name == "Weight"]
            weight = weights[0] if weights else None
            if not creatinine and not (weight and urine):
                kinds["not assessable (excluded)"] += 1
                rows = []
            else:
                by_c = creatinine_onset(creatinine)
                by_u = urine_onset(urine, weight) if weight else math.inf
                onset = min(by_c, by_u)
                kinds["no onset in 48 h" if onset > 48 else ("creatinine first" if by_c <= by_u else "urine first")] += 1
                rows = [(float(h), 1.0 if onset <= h + HORIZON else 0.0) for h in HOURS if h < onset]
            agree += rows == theirs.get(rid, [])
    print(f"stays: {stays}; rows as odegrud's: {agree}; differing: {stays - agree}")
    for kind, n in sorted(kinds.items()):
        print(f"  {kind}: {n}")
    print(f"charted urine hours: {urine_hours}; with several entries (the hour holds their mean): "
          f"{several_hours} ({100 * several_hours / max(urine_hours, 1):.1f}%) in {stays_several} stays")
    return 0 if agree == stays else 1


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    sys.exit(main(sys.argv[1], sys.argv[2]))
