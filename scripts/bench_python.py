#!/usr/bin/env python3
"""The Python path against the CLI, side by side, on release builds (docs/speed.md, "Python against the CLI").

Each figure is the median over REPS alternating pairs (CLI, Python, CLI, Python, ...), so a
drift of the machine's speed hits both. The CLI is timed as a whole process; the Python
call both inside its process (what the call costs a notebook, whose interpreter and
imports are already there) and as a whole process (interpreter start and imports too):

- train: `odegrud train` vs `odegrud.train`, same config (GRU-D on set-a for EPOCHS epochs
  when PHYSIONET_DIR is set, else on the synthetic dataset), each in a fresh run folder,
  the data cache built beforehand;
- predict: `odegrud predict --json` vs `Model.predict_proba` on the same file (every set-a
  record from the archive, else the synthetic observations);
- Dataset.from_long on a 1,000,000-row long DataFrame (10,000 records, 20 variables): the
  frame written as the reader's CSV, and that plus the full preparation, beside
  `odegrud prepare --card` of the same files.

Usage: scripts/bench_python.sh [REPS] (builds both and runs this in .venv-bench-python/).
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CLI = Path(os.environ.get("ODEGRUD_BIN", ROOT / "target" / "release" / "odegrud"))
PY = sys.executable
EPOCHS = int(os.environ.get("BENCH_EPOCHS", "5"))


def wall(cmd: list[str], env: dict | None = None) -> float:
    start = time.perf_counter()
    done = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, env=env)
    took = time.perf_counter() - start
    if done.returncode != 0:
        sys.exit(f"{' '.join(cmd)} failed:\n{done.stderr[-2000:]}")
    return took


def timed_python(code: str) -> tuple[float, float]:
    """Whole-process wall time of `python -c`, and the time the script measured in its call
    (it prints the seconds as its last line)."""
    start = time.perf_counter()
    done = subprocess.run([PY, "-c", code], cwd=ROOT, capture_output=True, text=True)
    took = time.perf_counter() - start
    if done.returncode != 0:
        sys.exit(f"python -c {code!r} failed:\n{done.stderr[-2000:]}")
    return took, float(done.stdout.strip().splitlines()[-1])


def paired(name: str, cli_cmd, py_code, reps: int) -> dict:
    """Alternating runs; the ratio Python/CLI pair by pair (the call, and the process)."""
    wall(cli_cmd(-1)), timed_python(py_code(-1))  # warm-up: caches, page cache
    cli_t, py_call, py_proc = [], [], []
    for i in range(reps):
        cli_t.append(wall(cli_cmd(i)))
        proc, call = timed_python(py_code(i))
        py_proc.append(proc)
        py_call.append(call)
    med = statistics.median
    call_ratios = [p / c for p, c in zip(py_call, cli_t)]
    row = {
        "what": name,
        "cli_process_s": med(cli_t),
        "python_call_s": med(py_call),
        "python_process_s": med(py_proc),
        "call_ratio_median": med(call_ratios),
        "call_ratio_min": min(call_ratios),
        "call_ratio_max": max(call_ratios),
        "process_ratio_median": med([p / c for p, c in zip(py_proc, cli_t)]),
    }
    print(json.dumps(row), flush=True)
    return row


TIMED = "import time, odegrud\nt = time.perf_counter()\n{call}\nprint(time.perf_counter() - t)"


def main() -> None:
    reps = int(sys.argv[1]) if len(sys.argv) > 1 else 5
    tmp = Path(tempfile.mkdtemp(prefix="odegrud-bench-py-"))
    phys = os.environ.get("PHYSIONET_DIR")
    on_seta = bool(phys) and (Path(phys) / "set-a.tar.gz").exists()
    cfg = ROOT / "configs" / ("mortality" if on_seta else "synthetic") / "grud.yaml"
    overrides = {"training.epochs": EPOCHS, "training.patience": 100}
    sets = [a for k, v in overrides.items() for a in ("--set", f"{k}={v}")]
    wall([str(CLI), "train", "--config", str(cfg), *sets, "--out", str(tmp / "warm"), "--prepare-only"])
    cache = tmp / "warm" / "cache"

    def fresh(kind: str, i: int) -> Path:
        out = tmp / f"{kind}{i}"
        out.mkdir(exist_ok=True)
        if not (out / "cache").exists():
            (out / "cache").symlink_to(cache)
        return out

    cli_train_in = lambda kind: lambda i: [str(CLI), "train", "--config", str(cfg), *sets, "--out", str(fresh(kind, i))]
    cli_train = cli_train_in("cli")
    py_train = lambda i: TIMED.format(call=f"odegrud.train({str(cfg)!r}, set={overrides!r}, out={str(fresh('py', i))!r}, progress=False)")
    # The default: a tqdm bar, for which the trainer waits on Python after every batch.
    py_train_bar = lambda i: TIMED.format(call=f"odegrud.train({str(cfg)!r}, set={overrides!r}, out={str(fresh('pybar', i))!r})")
    data = "set-a" if on_seta else "synthetic"
    rows = [paired(f"train, GRU-D, {data}, {EPOCHS} epochs", cli_train, py_train, reps)]
    rows.append(paired(f"train, GRU-D, {data}, {EPOCHS} epochs, tqdm bar (progress=True)", cli_train_in("clibar"), py_train_bar, reps))

    model = tmp / "model.safetensors"
    wall([str(CLI), "export", "--run", str(next((tmp / "cli0").glob("*-fold0-seed0"))), "--out", str(model)])
    if on_seta:
        records, what = Path(phys) / "set-a.tar.gz", "predict, GRU-D, 4000 set-a records (archive)"
    else:
        records, what = ROOT / "datasets" / "synthetic" / "observations.csv.gz", "predict, GRU-D, 400 synthetic records"
    cli_predict = lambda i: [str(CLI), "predict", "--model", str(model), "--record", str(records), "--json"]
    py_predict = lambda i: TIMED.format(call=f"odegrud.load({str(model)!r}).predict_proba({str(records)!r})")
    rows.append(paired(what, cli_predict, py_predict, reps))

    rows.append(conversion(tmp))
    (tmp / "bench.json").write_text(json.dumps(rows, indent=2))
    print(f"wrote {tmp / 'bench.json'}")


def conversion(tmp: Path) -> dict:
    """Dataset.from_long on 1,000,000 observation rows (10,000 records, 20 variables)."""
    import numpy as np
    import pandas as pd

    import odegrud
    from odegrud import _frames

    rng = np.random.default_rng(0)
    n, records = 1_000_000, 10_000
    ids = np.sort(rng.integers(1, records + 1, size=n))
    obs = pd.DataFrame(
        {
            "id": ids,
            "time": np.round(rng.uniform(0, 48, size=n), 3),
            "variable": pd.Categorical.from_codes(rng.integers(0, 20, size=n), categories=[f"v{j}" for j in range(20)]),
            "value": rng.normal(size=n),
        }
    )
    outcomes = pd.DataFrame({"id": np.arange(1, records + 1), "y": rng.integers(0, 2, size=records)})
    card = {"labels": ["y"], "window_hours": 48}
    times, write_times, cli_times = [], [], []
    for i in range(3):
        start = time.perf_counter()
        ds = odegrud.Dataset.from_long(obs, outcomes, card=card, path=tmp / f"conv{i}")
        times.append(time.perf_counter() - start)
        start = time.perf_counter()
        _frames.write_observations(obs, _frames.DEFAULT_COLUMNS, tmp / f"conv{i}" / "again.csv")
        write_times.append(time.perf_counter() - start)
        cli_times.append(wall([str(CLI), "prepare", "--card", str(ds.card_path), "--out", str(tmp / f"conv{i}" / "cli.h5")]))
    med = statistics.median
    row = {
        "what": "Dataset.from_long, 1,000,000 rows (10,000 records)",
        "from_long_s": med(times),
        "frame_to_csv_s": med(write_times),
        "cli_prepare_same_files_s": med(cli_times),
        "from_long_runs": [round(t, 3) for t in times],
    }
    print(json.dumps(row), flush=True)
    return row


if __name__ == "__main__":
    main()
