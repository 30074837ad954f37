"""The Optuna hyperparameter search: a tiny study end to end, its tables, and its errors."""

import csv
import json

import pytest
import yaml

pytest.importorskip("stable_baselines3", reason="stable-baselines3 is not installed")
pytest.importorskip("optuna", reason="optuna is not installed (the 'tune' extra)")

from agents.train import default_hyperparams  # noqa: E402
from agents.tune import main, tune  # noqa: E402

TASK = "CarLikeSLAM-Explore-v0"


@pytest.mark.integration
def test_a_tiny_study_writes_its_tables_and_continues(tmp_path):
    out = tmp_path / "study"
    s = tune("sac", TASK, trials=2, timesteps=120, out=out, eval_episodes=1,
             n_evaluations=2, startup=1, command="python -m agents.tune ...")
    assert s["states"]["COMPLETE"] == 2
    rows = list(csv.DictReader(open(out / "trials.csv")))
    assert [r["state"] for r in rows] == ["COMPLETE", "COMPLETE"]
    # trial 0 scores the shipped entry: the search has to beat it
    assert [r["shipped"] for r in rows] == ["True", "False"]
    shipped = json.loads(rows[0]["hyperparams"])
    assert {k: shipped[k] for k in ("learning_rate", "batch_size", "gamma")} == {
        k: default_hyperparams("sac", TASK)[k] for k in ("learning_rate", "batch_size", "gamma")}
    assert all(len(r["evaluations"].split()) == 2 for r in rows)
    best = yaml.safe_load((out / "best.yml").read_text())["sac"][TASK]
    sampled = json.loads(rows[s["best"]["number"]]["hyperparams"])
    # the shipped entry with the best trial's values on top, readable by agents.train
    assert best == {**default_hyperparams("sac", TASK), **sampled}
    assert best["gradient_steps"] == best["train_freq"]
    assert float(rows[s["best"]["number"]]["value"]) == pytest.approx(
        max(float(r["value"]) for r in rows), abs=1e-3)
    info = json.loads((out / "tune.json").read_text())
    assert info["invocations"][0]["command"] == "python -m agents.tune ..."
    # the journal keeps the study: a rerun adds trials to it, and confirms the best
    s2 = tune("sac", TASK, trials=1, timesteps=120, out=out, eval_episodes=1,
              n_evaluations=2, startup=1, confirm=1, confirm_seeds=1)
    assert s2["states"]["COMPLETE"] == 3
    assert len(list(csv.DictReader(open(out / "trials.csv")))) == 3
    conf = list(csv.DictReader(open(out / "confirm.csv")))
    assert "True" in [r["shipped"] for r in conf] and 1 <= len(conf) <= 2
    assert all(len(r["values"].split()) == 2 for r in conf)  # seed 0 and one more
    pick = max(conf, key=lambda r: float(r["mean"]))
    best = yaml.safe_load((out / "best.yml").read_text())["sac"][TASK]
    assert best == {**default_hyperparams("sac", TASK), **json.loads(pick["hyperparams"])}
    assert len(json.loads((out / "tune.json").read_text())["invocations"]) == 2
    # a study is scored one way: other evaluation settings go elsewhere
    with pytest.raises(ValueError, match="use another --out"):
        tune("sac", TASK, trials=1, timesteps=999, out=out, eval_episodes=1)


@pytest.mark.parametrize("argv, message", [
    (["--trials", "-1"], "trials must be an integer >= 0, got -1"),
    (["--jobs", "0"], "jobs must be an integer >= 1, got 0"),
    (["--filter", "kalman"], "filter must be one of"),
])
def test_bad_arguments_are_one_line_errors_with_no_output(tmp_path, capsys, argv, message):
    out = tmp_path / "never"
    with pytest.raises(SystemExit) as exc:
        main([*argv, "--out", str(out)])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert not out.exists()
