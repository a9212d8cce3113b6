#!/usr/bin/env python3
"""Converts PhysioNet 2012 records into odegrud's long format (docs/own_data.md).

    scripts/physionet_to_long.py RECORDS OUTCOMES OUT_DIR

RECORDS is set-a.tar.gz (or a folder of <RecordID>.txt), OUTCOMES is Outcomes-a.txt.
OUT_DIR receives:
  observations.csv.gz   id,time,variable,value  (time as HH:MM, values as written)
  outcomes.csv          id,in_hospital_death,length_of_stay_lt_3,cardiac_icutype_le_2,surgical_icutype_2_or_4
  physionet2012.card.yaml  the dataset card: the 41 channels in odegrud's order with the
                           plausibility ranges of src/data/channels.rs, statics at time 0

The conversion keeps what the native reader keeps: RecordID lines become the id column,
-1 ("not recorded") values of the descriptors and Weight are left out, everything else is
copied verbatim (implausible values stay; the card's ranges drop them). The labels are the
ones src/data/labels.rs derives (ICUType from the record's time-0 rows).
tests/long_format_physionet.rs checks that `prepare` on the result is bit-identical to the
native reader. Standard library only; never commit the output (it is PhysioNet data).
"""
import csv
import gzip
import io
import os
import sys
import tarfile

# Channel order and plausibility ranges: copied from src/data/channels.rs (SERIES, STATIC,
# RANGES). The identity test fails if they drift apart.
SERIES = [
    "ALP", "ALT", "AST", "Albumin", "BUN", "Bilirubin", "Cholesterol", "Creatinine", "DiasABP",
    "FiO2", "GCS", "Glucose", "HCO3", "HCT", "HR", "K", "Lactate", "MAP", "MechVent", "Mg",
    "NIDiasABP", "NIMAP", "NISysABP", "Na", "PaCO2", "PaO2", "Platelets", "RespRate", "SaO2",
    "SysABP", "Temp", "TroponinI", "TroponinT", "Urine", "WBC", "Weight", "pH",
]
STATIC = ["Age", "Gender", "Height", "ICUType"]
RANGES = [
    ("0.0", "5000.0"), ("0.0", "20000.0"), ("0.0", "20000.0"), ("0.5", "8.0"), ("0.0", "300.0"),
    ("0.0", "80.0"), ("10.0", "1000.0"), ("0.0", "40.0"), ("0.0", "300.0"), ("0.21", "1.0"),
    ("3.0", "15.0"), ("10.0", "2000.0"), ("0.0", "60.0"), ("5.0", "80.0"), ("0.0", "300.0"),
    ("1.0", "12.0"), ("0.0", "40.0"), ("0.0", "300.0"), ("0.0", "1.0"), ("0.0", "10.0"),
    ("0.0", "300.0"), ("0.0", "300.0"), ("0.0", "300.0"), ("90.0", "200.0"), ("5.0", "200.0"),
    ("10.0", "800.0"), ("0.0", "2000.0"), ("0.0", "100.0"), ("0.0", "100.0"), ("0.0", "300.0"),
    ("15.0", "45.0"), ("0.0", "100.0"), ("0.0", "50.0"), ("0.0", "20000.0"), ("0.0", "500.0"),
    ("20.0", "300.0"), ("6.5", "8.0"),
    ("0.0", "120.0"), ("0.0", "1.0"), ("100.0", "250.0"), ("1.0", "4.0"),
]
MINUS_ONE_IS_MISSING = set(STATIC) | {"Weight"}
LABELS = ["in_hospital_death", "length_of_stay_lt_3", "cardiac_icutype_le_2", "surgical_icutype_2_or_4"]


def record_texts(path):
    """Yields (name, text) of every *.txt record."""
    if os.path.isdir(path):
        for name in sorted(os.listdir(path)):
            if name.endswith(".txt") and not name.startswith("."):
                with open(os.path.join(path, name), encoding="utf-8") as f:
                    yield name, f.read()
        return
    with tarfile.open(path) as tar:
        for m in tar:
            base = m.name.rsplit("/", 1)[-1]
            if m.isfile() and base.endswith(".txt") and not base.startswith("."):
                yield m.name, tar.extractfile(m).read().decode("utf-8")


def convert_record(name, text):
    """(record id, [(time, parameter, value)], ICUType or None) of one record file."""
    rows, rid, icu = [], None, []
    lines = text.lstrip("\ufeff").splitlines()
    for line in lines[1:]:
        line = line.strip()
        if not line:
            continue
        t, p, v = [f.strip() for f in line.split(",")]
        if p == "RecordID":
            rid = int(v)
            continue
        if p in MINUS_ONE_IS_MISSING and float(v) == -1.0:
            continue
        rows.append((t, p, v))
        lo, hi = RANGES[len(SERIES) + STATIC.index("ICUType")]
        if p == "ICUType" and float(lo) <= float(v) <= float(hi):
            icu.append(float(v))
    if rid is None:
        rid = int(name.rsplit("/", 1)[-1][:-4])
    return rid, rows, (sum(icu) / len(icu) if icu else None)


def labels(outcome, icu):
    """The four labels of src/data/labels.rs."""
    los = float(outcome["Length_of_stay"])
    icu_r = None if icu is None else int(icu + 0.5)
    return [
        int(outcome["In-hospital_death"] == "1"),
        int(0.0 <= los < 3.0),
        int(icu_r is not None and icu_r <= 2),
        int(icu_r in (2, 4)),
    ]


def write_card(path):
    with open(path, "w", encoding="utf-8") as f:
        f.write("# PhysioNet 2012 in odegrud's long format (made by scripts/physionet_to_long.py).\n")
        f.write("name: physionet2012\nfiles:\n  observations: observations.csv.gz\n  outcomes: outcomes.csv\n")
        f.write('time_unit: "hh:mm"\nwindow_hours: 48\nresolution_minutes: 60\n')
        f.write("labels: [" + ", ".join(LABELS) + "]\nvariables:\n")
        for i, name in enumerate(SERIES + STATIC):
            lo, hi = RANGES[i]
            static = ", static: true" if name in STATIC else ""
            f.write(f"  - {{name: {name}, range: [{lo}, {hi}]{static}}}\n")


def main():
    if len(sys.argv) != 4:
        sys.exit(__doc__)
    records, outcomes_path, out = sys.argv[1:]
    os.makedirs(out, exist_ok=True)
    with open(outcomes_path, encoding="utf-8") as f:
        outcomes = {int(r["RecordID"]): r for r in csv.DictReader(f)}
    icu_of = {}
    with gzip.open(os.path.join(out, "observations.csv.gz"), "wt", encoding="utf-8", newline="", compresslevel=6) as g:
        g.write("id,time,variable,value\n")
        for name, text in record_texts(records):
            rid, rows, icu = convert_record(name, text)
            icu_of[rid] = icu
            g.write("".join(f"{rid},{t},{p},{v}\n" for t, p, v in rows))
    with open(os.path.join(out, "outcomes.csv"), "w", encoding="utf-8", newline="") as f:
        f.write("id," + ",".join(LABELS) + "\n")
        for rid in sorted(outcomes):
            if rid in icu_of:
                f.write(f"{rid}," + ",".join(map(str, labels(outcomes[rid], icu_of[rid]))) + "\n")
    write_card(os.path.join(out, "physionet2012.card.yaml"))
    print(f"{len(icu_of)} records written to {out}", file=sys.stderr)


if __name__ == "__main__":
    main()
