"""What experiments/input_transforms/log_inputs_card.py and experiments/input_transforms/rank_inputs_card.py share: the long-format
PhysioNet card that scripts/physionet_to_long.py wrote, read whole, and a copy of it written
with other values and ranges. Standard library only; both are PhysioNet data (never commit them).
"""
import csv
import gzip
import os
import re
import shutil

RANGE = re.compile(r"\{name: (\w+), range: \[([-\d.]+), ([-\d.]+)\]\}")


def read_card(plain):
    """(header, observation rows, card text, {variable: (lo, hi)}) of the card in PLAIN."""
    rows = list(csv.reader(gzip.open(os.path.join(plain, "observations.csv.gz"), "rt")))
    card = open(os.path.join(plain, "physionet2012.card.yaml")).read()
    ranges = {m.group(1): (float(m.group(2)), float(m.group(3))) for m in RANGE.finditer(card)}
    return rows[0], rows[1:], card, ranges


def write_card(plain, out, header, rows, card, new_ranges):
    """The card in OUT: these observation rows, the card text with each variable of
    NEW_RANGES ({variable: (lo, hi)}) given that range, and PLAIN's outcomes."""
    os.makedirs(out, exist_ok=True)
    with gzip.open(os.path.join(out, "observations.csv.gz"), "wt", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        w.writerows(rows)
    for k, (lo, hi) in new_ranges.items():
        card = re.sub(r"\{name: %s, range: \[[-\d.]+, [-\d.]+\]\}" % k, "{name: %s, range: [%r, %r]}" % (k, lo, hi), card)
    open(os.path.join(out, "physionet2012.card.yaml"), "w").write(card)
    shutil.copy(os.path.join(plain, "outcomes.csv"), out)
