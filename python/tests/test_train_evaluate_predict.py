"""train, evaluate, export and predict from Python give the CLI's numbers to the last bit."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

import odegrud
from conftest import run_cli, tiny_grud_config


def test_a_run_from_python_is_the_run_from_the_cli(tmp_path, cli, synthetic_card):
    cfg = tiny_grud_config(tmp_path, synthetic_card)
    ds = odegrud.Dataset.from_card(synthetic_card)
    assert ds.records == 390 and ds.tasks == ["death", "long_stay"] and ds.folds == 5
    run = odegrud.train(cfg, data=ds, out=tmp_path / "py", progress=False)
    run_cli(cli, "train", "--config", str(cfg), "--out", str(tmp_path / "cli"))
    cli_summary = json.loads((tmp_path / "cli" / run.dir.name / "summary.json").read_text())
    assert run.summary["test"] == cli_summary["test"]
    assert run.summary["best_epoch"] == cli_summary["best_epoch"]
    assert len(run.history) == run.summary["epochs_run"] == 3

    # evaluate: the same JSON as `odegrud evaluate --json`.
    ours = run.evaluate(bootstrap=50)
    theirs = json.loads(run_cli(cli, "evaluate", "--run", str(run.dir), "--json", "--bootstrap", "50"))
    assert ours == theirs
    assert 0.0 < ours["auroc"] < 1.0

    # export + predict_proba from a DataFrame: the probabilities of `odegrud predict --json`.
    model = run.export(tmp_path / "grud.safetensors")
    assert model.tasks == ["death", "long_stay"] and model.kind == "grud"
    folder = synthetic_card.parent
    obs = pd.read_csv(folder / "observations.csv.gz")
    obs["value"] = obs["value"] * 1.000123 + 0.0101  # many digits: the text must round-trip
    statics = pd.read_csv(folder / "statics.csv")
    proba = model.predict_proba(obs, statics=statics)
    assert proba.shape == (400, 2)  # every record, the 10 without an outcome too
    # The CLI reads observation rows only: write the statics as time-0 rows, as the card says they enter.
    long_statics = statics.melt(id_vars=["stay_id"], var_name="item", value_name="value").assign(minute=0)
    both = pd.concat([long_statics[["stay_id", "minute", "item", "value"]], obs])
    both.to_csv(tmp_path / "all.csv", index=False)
    lines = run_cli(cli, "predict", "--model", str(tmp_path / "grud.safetensors"), "--record", str(tmp_path / "all.csv"), "--json")
    rows = [json.loads(l) for l in lines.splitlines()]
    assert [r["record_id"] for r in rows] == model.last_ids.tolist()
    cli_proba = np.array([[r["probabilities"][t] for t in model.tasks] for r in rows])
    assert np.array_equal(proba, cli_proba), np.abs(proba - cli_proba).max()
    frame = model.predict_frame(obs, statics=statics)
    assert list(frame.columns) == model.tasks and frame.index.name == "record_id"


def test_overrides_fold_and_seed_reach_the_config(tmp_path, synthetic_card):
    cfg = tiny_grud_config(tmp_path, synthetic_card, epochs=1)
    run = odegrud.train(cfg, set={"optimizer.lr": 0.001, "model.hidden": 8}, fold=2, seed=5, out=tmp_path / "r", progress=False)
    saved = (run.dir / "config.yaml").read_text()
    assert "lr: 0.001" in saved and "hidden: 8" in saved and "fold: 2" in saved and "seed: 5" in saved
    assert run.summary["fold"] == 2 and run.summary["seed"] == 5


def test_from_long_reads_the_frames_as_the_card_reads_its_files(tmp_path, synthetic_card):
    folder = synthetic_card.parent
    obs = pd.read_csv(folder / "observations.csv.gz")
    # Values with many digits (the shipped ones are whole numbers), written by pandas for the
    # card's files: the frame's path must read back the same float32s.
    obs["value"] = obs["value"] * 1.000123 + 0.0101
    files = tmp_path / "files"
    files.mkdir()
    obs.to_csv(files / "observations.csv.gz", index=False)
    for name in ("outcomes.csv", "statics.csv"):
        (files / name).write_bytes((folder / name).read_bytes())
    (files / "synthetic.card.yaml").write_text(synthetic_card.read_text())
    synthetic_card = files / "synthetic.card.yaml"
    outcomes = pd.read_csv(folder / "outcomes.csv")
    statics = pd.read_csv(folder / "statics.csv")
    card = {
        "name": "synthetic",
        "columns": {"id": "stay_id", "time": "minute", "variable": "item", "value": "value"},
        "time_unit": "minutes",
        "window_hours": 48,
        "labels": ["death", "long_stay"],
        "variables": [
            {"name": "HR", "range": [0, 300]}, {"name": "MAP", "range": [0, 300]}, {"name": "RespRate", "range": [0, 100]},
            {"name": "Temp", "range": [25, 45]}, {"name": "Lactate", "range": [0, 40]}, {"name": "Creatinine", "range": [0, 40]},
            {"name": "age", "range": [0, 120], "static": True}, {"name": "sex", "range": [0, 1], "static": True},
        ],
    }
    from_frames = odegrud.Dataset.from_long(obs, outcomes, statics=statics, card=card, path=tmp_path / "ds")
    from_files = odegrud.Dataset.from_card(synthetic_card)
    assert from_frames._summary == from_files._summary
    # The same trained model, to the bit: train both for one epoch.
    cfg = tiny_grud_config(tmp_path, synthetic_card, epochs=1)
    a = odegrud.train(cfg, data=from_frames, out=tmp_path / "a", progress=False)
    b = odegrud.train(cfg, data=from_files, out=tmp_path / "b", progress=False)
    assert a.summary["test"] == b.summary["test"]
    # A pyarrow Table is taken too, where pyarrow is installed.
    try:
        import pyarrow as pa
    except ImportError:
        return
    again = odegrud.Dataset.from_long(pa.Table.from_pandas(obs), outcomes, statics=statics, card=card, path=tmp_path / "ds2")
    assert again._summary == from_files._summary


def test_a_default_dataset_folder_is_named_by_the_frames_content(tmp_path, monkeypatch):
    monkeypatch.setenv("ODEGRUD_DATA", str(tmp_path))
    ids = np.arange(1, 41)
    obs = pd.DataFrame({"id": np.repeat(ids, 2), "time": np.tile([0.5, 3.0], 40), "variable": ["a", "b"] * 40, "value": np.arange(80.0)})
    outcomes = pd.DataFrame({"id": ids, "y": ids % 2})
    a = odegrud.Dataset.from_long(obs, outcomes, card={"labels": ["y"]})
    b = odegrud.Dataset.from_long(obs.copy(), outcomes.copy(), card={"labels": ["y"]})
    assert a.card_path == b.card_path and a.card_path.parent.parent == tmp_path
    c = odegrud.Dataset.from_long(obs.assign(value=obs["value"] + 1), outcomes, card={"labels": ["y"]})
    assert c.card_path != a.card_path
    assert a.channels == ["a", "b"] and a.records == 40 and a.tasks == ["y"] and a.positives == [20]


def test_an_ensemble_file_predicts_the_mean_of_its_members(tmp_path, cli, synthetic_card):
    cfg = tiny_grud_config(tmp_path, synthetic_card, epochs=1)
    runs = [odegrud.train(cfg, seed=s, out=tmp_path / "r", progress=False) for s in (0, 1)]
    singles = [r.export(tmp_path / f"m{i}.safetensors") for i, r in enumerate(runs)]
    run_cli(cli, "export", "--run", str(runs[0].dir), "--run", str(runs[1].dir), "--out", str(tmp_path / "e.safetensors"))
    ensemble = odegrud.load(tmp_path / "e.safetensors")
    from_python = odegrud.export_ensemble(runs, tmp_path / "py.safetensors")
    assert len(from_python.members) == 2
    assert len(ensemble.members) == 2 and len(singles[0].members) == 1 and "members=2" in repr(ensemble)
    obs = pd.read_csv(synthetic_card.parent / "observations.csv.gz")
    p = [m.predict_proba(obs) for m in singles]
    assert not np.allclose(p[0], p[1]), "the seeds should disagree, else the check is vacuous"
    assert np.allclose(ensemble.predict_proba(obs), (p[0] + p[1]) / 2, rtol=0, atol=1e-12)
    assert np.array_equal(from_python.predict_proba(obs), ensemble.predict_proba(obs))
    # evaluate: the CLI's JSON for the two seeds of fold 0 together.
    ours = odegrud.evaluate_ensemble(runs, bootstrap=50)
    theirs = json.loads(run_cli(cli, "evaluate", "--run", str(runs[0].dir), "--run", str(runs[1].dir), "--json", "--bootstrap", "50"))
    assert ours == theirs and "the mean of 2 runs" in ours["scored"]
    assert ours["auroc"] != runs[0].evaluate(bootstrap=50)["auroc"]
