#!/usr/bin/env python3
"""Training throughput of PyPOTS's GRU-D (PyTorch, CPU) on odegrud's prepared data.

The reference side of the GRU-D speed benchmark: it reads the same HDF5 cache
that `odegrud bench-train` reads, builds the dense hourly (N, 48, D) tensors
PyPOTS expects, trains `pypots.classification.GRUD` for mortality on one fold's
training records and prints ONE JSON line on stdout, e.g.

  {"impl": "pypots", "samples_per_sec": 812.3, "epochs": 2, "n_train": 512, ...}

Everything else (PyPOTS's banner and logs) goes to stderr, so
`python bench_pypots.py ... | tail -n1` or `| jq` works.

Pass --threads explicitly and give the Rust side the same number: on a busy
2-core machine torch's OpenMP threads spin-wait, and --threads 2 ran 13x slower
than --threads 1 here while other jobs held the cores.

Set up the environment first with scripts/bench_pypots_setup.sh, then e.g.

  .venv-bench/bin/python scripts/bench_pypots.py --h5 data/cache.h5 --fold 0 \
      --epochs 2 --batch 64 --hidden 64 --threads 2
"""

import argparse
import contextlib
import json
import logging
import sys
import time

import h5py
import numpy as np

N_STEPS = 48  # hourly bins over the first 48 hours of the ICU stay


def read_cache(path, fold):
    """Reads the odegrud HDF5 cache. The only place that knows its layout.

    Returns a dict of numpy arrays: offsets (N+1,) int64 into the ragged step
    arrays; times (S,) hours; x, m (S, D) raw values (0 where unobserved) and
    observation mask; labels (N, K); train (n,) record indices of the fold's
    training split; mean, std (D,) the fold's normalisation statistics.
    """
    with h5py.File(path, "r") as f:
        g = f[f"folds/{fold}"]
        return {
            "offsets": f["offsets"][()].astype(np.int64),
            "times": f["times"][()].astype(np.float64),
            "x": f["x"][()].astype(np.float32),
            "m": f["m"][()].astype(np.float32),
            "labels": f["labels"][()].astype(np.float32),
            "train": g["train"][()].astype(np.int64),
            "mean": g["mean"][()].astype(np.float32),
            "std": g["std"][()].astype(np.float32),
        }


def dense_hourly(cache, records):
    """Dense (n, 48, D) float32 array of z-scored values, NaN where unobserved.

    Step s of a record goes to bin round(time) clipped to 0..47 (times are
    already hourly bin indices). If two steps share a bin, the later
    observation of a feature wins, as with last-observation-carried-forward.
    """
    offsets, x, m = cache["offsets"], cache["x"], cache["m"]
    n_features = x.shape[1]
    std = np.where(cache["std"] > 0, cache["std"], 1.0).astype(np.float32)  # constant features
    dense = np.full((len(records), N_STEPS, n_features), np.nan, dtype=np.float32)
    # One row per step of the selected records: (row in dense, step index in the cache).
    lengths = offsets[records + 1] - offsets[records]
    rows = np.repeat(np.arange(len(records)), lengths)
    steps = np.concatenate([np.arange(offsets[r], offsets[r + 1]) for r in records]) if len(records) else np.zeros(0, np.int64)
    bins = np.clip(np.rint(cache["times"][steps]), 0, N_STEPS - 1).astype(np.int64)
    step_idx, feat = np.nonzero(m[steps] > 0)
    z = (x[steps[step_idx], feat] - cache["mean"][feat]) / std[feat]
    # Fancy assignment applies in order, so for duplicate (row, bin, feat) the last step wins.
    dense[rows[step_idx], bins[step_idx], feat] = z
    return dense


class ErrorCounter(logging.Handler):
    """Counts ERROR records: PyPOTS's training loop logs an exception raised
    after the first epoch and carries on, which would make the timing a lie."""

    def __init__(self):
        super().__init__(level=logging.ERROR)
        self.messages = []

    def emit(self, record):
        self.messages.append(record.getMessage())


def watch_pypots_errors():
    """Attaches an ErrorCounter to PyPOTS's logger, where this version has one there."""
    counter = ErrorCounter()
    try:
        from pypots.utils.logging import logger
    except ImportError:  # a layout we do not know: count nothing rather than fail
        return counter
    logger.addHandler(counter)
    return counter


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--h5", required=True, help="odegrud HDF5 cache")
    p.add_argument("--fold", type=int, default=0)
    p.add_argument("--epochs", type=int, default=2)
    p.add_argument("--batch", type=int, default=64)
    p.add_argument("--hidden", type=int, default=64)
    p.add_argument("--threads", type=int, default=None, help="torch intra-op threads (default: torch's own choice)")
    p.add_argument("--task", type=int, default=0, help="label column (0 = in-hospital mortality)")
    p.add_argument("--seed", type=int, default=0)
    return p.parse_args(argv)


def main(argv=None):
    args = parse_args(argv)
    # PyPOTS prints a banner on import and logs while training: keep stdout for the JSON.
    with contextlib.redirect_stdout(sys.stderr):
        import torch
        import pypots
        from pypots.classification import GRUD

        if args.threads:
            torch.set_num_threads(args.threads)
        torch.manual_seed(args.seed)
        np.random.seed(args.seed)

        cache = read_cache(args.h5, args.fold)
        train = cache["train"]
        X = dense_hourly(cache, train)
        y = cache["labels"][train, args.task].astype(np.int64)
        model = GRUD(
            n_steps=N_STEPS,
            n_features=X.shape[2],
            n_classes=2,
            rnn_hidden_size=args.hidden,
            batch_size=args.batch,
            epochs=args.epochs,
            patience=None,  # no early stopping: run every epoch
            device="cpu",
            saving_path=None,  # no checkpoints, no tensorboard files
            model_saving_strategy=None,
            verbose=False,
        )
        # fit() first builds its dataset (LOCF filling, deltas, empirical mean);
        # time the training loop alone as well, by wrapping the method fit calls.
        loop_seconds = []
        train_loop = getattr(model, "_train_model", None)
        if train_loop is not None:
            def timed_train_loop(*a, **kw):
                t0 = time.perf_counter()
                try:
                    return train_loop(*a, **kw)
                finally:
                    loop_seconds.append(time.perf_counter() - t0)
            model._train_model = timed_train_loop

        errors = watch_pypots_errors()
        t0 = time.perf_counter()
        model.fit({"X": X, "y": y})  # no validation set: pure training throughput
        fit_seconds = time.perf_counter() - t0

    if errors.messages:
        sys.exit(f"PyPOTS training logged errors: {errors.messages}")
    seconds = loop_seconds[0] if loop_seconds else fit_seconds
    result = {
        "impl": "pypots",
        "samples_per_sec": len(train) * args.epochs / seconds,
        "epochs": args.epochs,
        "n_train": int(len(train)),
        "seconds": seconds,  # training loop only
        "fit_seconds": fit_seconds,  # including PyPOTS's dataset preparation
        "batch": args.batch,
        "hidden": args.hidden,
        "n_features": int(X.shape[2]),
        "torch_threads": torch.get_num_threads(),
        "torch": torch.__version__,
        "pypots": pypots.__version__,
    }
    print(json.dumps(result), flush=True)


if __name__ == "__main__":
    main()
