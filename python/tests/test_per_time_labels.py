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
