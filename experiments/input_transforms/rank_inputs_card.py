#!/usr/bin/env python3
"""Rank (quantile-normal) inputs for GRU-D (issue 24): a copy of a long-format PhysioNet card
whose continuous series hold the normal score of their rank among one fold's training values.

    experiments/input_transforms/rank_inputs_card.py PLAIN_DIR SPLITS_CSV OUT_DIR

PLAIN_DIR is what scripts/physionet_to_long.py wrote; SPLITS_CSV is a table with columns
record_id and split (train / val / test) for one fold, e.g. what `odegrud features` writes
for the plain card. Per series variable with at least 10 distinct training values (MechVent,
the 0/1 series, stays), the plausible values of the training records (inside the card's
range) are sorted, and every plausible value v becomes Phi^-1(p), p = its mid-rank among
them / n, clipped to [0.5/n, 1 - 0.5/n]; implausible values are dropped here, as the card
would drop them, and the variable's range becomes [-10, 10]. Statics (Age, Height, ...) keep
their values. Only training records shape the transform (the test fold is never read for
it). Standard library only (and experiments/input_transforms/card_values.py); the output is PhysioNet data
(never commit it).
"""
import bisect
import csv
import sys
from collections import defaultdict
from statistics import NormalDist

from card_values import read_card, write_card

MIN_DISTINCT = 10


def main(plain, splits_csv, out):
    train = {row["record_id"] for row in csv.DictReader(open(splits_csv)) if row["split"] == "train"}
    header, body, card, ranges = read_card(plain)
    plausible = lambda name, v: ranges[name][0] <= v <= ranges[name][1]
    fitted = defaultdict(list)
    for rid, _, name, v in body:
        if rid in train and name in ranges and plausible(name, float(v)):
            fitted[name].append(float(v))
    ranked = {k: sorted(v) for k, v in fitted.items() if len(set(v)) >= MIN_DISTINCT}
    normal = NormalDist()

    def score(name, v):
        xs = ranked[name]
        n = len(xs)
        p = (bisect.bisect_left(xs, v) + bisect.bisect_right(xs, v)) / 2 / n
        return normal.inv_cdf(min(max(p, 0.5 / n), 1 - 0.5 / n))

    def transformed(r):
        if r[2] not in ranked:
            return r
        v = float(r[3])
        # An implausible value is dropped here, as the card would drop it.
        return r[:3] + [repr(score(r[2], v))] if plausible(r[2], v) else None

    rows = (t for t in map(transformed, body) if t is not None)
    write_card(plain, out, header, rows, card, {k: (-10.0, 10.0) for k in ranked})
    print(f"{len(train)} training records; ranked: {', '.join(sorted(ranked))}")


if __name__ == "__main__":
    main(*sys.argv[1:4])
