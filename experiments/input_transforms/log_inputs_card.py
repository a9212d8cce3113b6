#!/usr/bin/env python3
"""Log inputs for GRU-D (issue 24): a copy of a long-format PhysioNet card whose heavy-tailed
variables hold log(1 + value) instead of the value.

    experiments/input_transforms/log_inputs_card.py PLAIN_DIR LOG_DIR

PLAIN_DIR is what scripts/physionet_to_long.py wrote. A variable is logged when the
skewness of its plausible values (inside the card's range, over every record; labels are not
read) is above 2 and its range starts at 0 or above; its range becomes log(1 + range) so the
card drops the same values. MechVent (0/1) stays. Prints the skewness table and the list.
Standard library only (and experiments/input_transforms/card_values.py); the output is PhysioNet data (never commit it).
"""
import math
import statistics
import sys
from collections import defaultdict

from card_values import read_card, write_card

SKEW_ABOVE = 2.0


def skewness(x):
    m, s = statistics.mean(x), statistics.pstdev(x)
    return sum(((a - m) / s) ** 3 for a in x) / len(x) if s > 0 else 0.0


def main(plain, out):
    header, body, card, ranges = read_card(plain)
    values = defaultdict(list)
    for _, _, name, v in body:
        if name in ranges and ranges[name][0] <= float(v) <= ranges[name][1]:
            values[name].append(float(v))
    skew = {k: skewness(v) for k, v in values.items() if len(v) > 10}
    logged = sorted(k for k, s in skew.items() if s > SKEW_ABOVE and ranges[k][0] >= 0 and k != "MechVent")
    for k in sorted(skew, key=lambda k: -skew[k]):
        print(f"{k:12s} skewness {skew[k]:7.2f}  values {len(values[k]):7d}  {'log' if k in logged else ''}")
    rows = (r[:3] + [repr(math.log1p(float(r[3])))] if r[2] in logged else r for r in body)
    write_card(plain, out, header, rows, card, {k: tuple(math.log1p(x) for x in ranges[k]) for k in logged})
    print("logged:", ", ".join(logged))


if __name__ == "__main__":
    main(*sys.argv[1:3])
