"""Per-time labels from DataFrames: an outcomes frame with a time column is one label row per
(id, time), trained as ``card_online`` and scored at every label time."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

import odegrud
from conftest import run_cli, tiny_grud_config


def frames(n: int = 60, seed: int = 0):
    """Stays of 24 hours, HR every hour, climbing over the 8 hours before an onset (a third of
    the stays); label rows at hours 2..23 before the onset, 1 when it is at most 6 h ahead."""
    rng = np.random.default_rng(seed)
    obs, out = [], []
    for i in range(1, n + 1):
        onset = 8 + i % 9 if i % 3 == 0 else None
        for h in range(24):
            ramp = 0.0 if onset is None else min(max((h - (onset - 8)) / 8, 0.0), 1.0)
            obs.append((i, h + 0.25, "HR", 80 + 6 * rng.normal() + 30 * ramp))
        for h in range(2, 24):
            if onset is not None and h >= onset:
                break
            out.append((i, float(h), int(onset is not None and h < onset <= h + 6)))
    return (pd.DataFrame(obs, columns=["id", "time", "variable", "value"]),
            pd.DataFrame(out, columns=["id", "time", "event"]))


def test_an_outcomes_frame_with_a_time_column_trains_online(tmp_path, cli):
    obs, outcomes = frames()
    ds = odegrud.Dataset.from_long(obs, outcomes, card={"window_hours": 24}, path=tmp_path / "data")
    assert ds.online and ds.label_rows == len(outcomes)
    assert ds.tasks == ["event"], "the time column is no task"
    assert ds.overrides()[-1] == "data.problem=card_online"
    cfg = tiny_grud_config(tmp_path, ds.card_path)
    run = odegrud.train(cfg, data=ds, out=tmp_path / "runs", progress=False)
    predictions = pd.read_csv(run.dir / "predictions.csv")
    assert list(predictions.columns) == ["record_id", "fold", "time", "label_event", "prob_event"]
    test_ids = set(predictions["record_id"])
    assert len(predictions) == int(outcomes["id"].isin(test_ids).sum()), "one row per label row of each test stay"
    merged = predictions.merge(outcomes, left_on=["record_id", "time"], right_on=["id", "time"])
    assert len(merged) == len(predictions) and (merged["label_event"] == merged["event"]).all()
    # Run.evaluate is `odegrud evaluate --json`: every label row of the test fold.
    ours = run.evaluate(bootstrap=20)
    theirs = json.loads(run_cli(cli, "evaluate", "--run", str(run.dir), "--json", "--bootstrap", "20"))
    assert ours == theirs and ours["n"] == len(predictions)


def test_a_stay_level_config_on_per_time_labels_names_the_fix(tmp_path):
    obs, outcomes = frames(30)
    ds = odegrud.Dataset.from_long(obs, outcomes, card={"window_hours": 24}, path=tmp_path / "data")
    cfg = tiny_grud_config(tmp_path, ds.card_path)
    with pytest.raises(odegrud.OdegrudError, match="card_online"):
        odegrud.train(cfg, set={"data.card": str(ds.card_path)}, out=tmp_path / "runs", progress=False)


def test_a_classifier_fits_and_predicts_per_time_labels_on_arrays(tmp_path):
    obs, outcomes = frames(60)
    n, hours = 60, np.arange(2, 24, dtype=float)
    X = np.full((n, 24, 1), np.nan)
    for row in obs.itertuples():
        X[row.id - 1, int(row.time), 0] = row.value
    times = np.broadcast_to(np.arange(24) + 0.25, (n, 24))
    y = np.full((n, len(hours)), np.nan)
    for row in outcomes.itertuples():
        y[row.id - 1, int(row.time) - 2] = row.event
    clf = odegrud.Classifier(kind="grud", hidden=8, epochs=3, lr=0.01, batch_size=16, out=str(tmp_path / "fit"))
    clf.fit(X, y, times=times, label_times=hours)
    assert clf.run_.summary["problem"] == "card_online"
    p = clf.predict_proba(X, times=times, label_times=hours)
    assert p.shape == (n, len(hours)) and np.isfinite(p).all() and ((0 <= p) & (p <= 1)).all()
    # The run's own test predictions are these (sample i is record i).
    run_rows = pd.read_csv(clf.run_.dir / "predictions.csv")
    for r in run_rows.itertuples():
        assert abs(p[r.record_id, int(r.time) - 2] - r.prob_y) < 1e-6, r
    # A label time NaN is no row: its probability is NaN too.
    some = hours.copy()
    some[-1] = np.nan
    q = clf.predict_proba(X, times=times, label_times=some)
    assert np.isnan(q[:, -1]).all() and np.allclose(q[:, :-1], p[:, :-1], atol=1e-6)
    with pytest.raises(odegrud.DataError, match="label_times"):
        clf.predict_proba(X, times=times)
