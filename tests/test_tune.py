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


def test_a_tiny_study_writes_its_tables_and_continues(tmp_path):
    out = tmp_path / "study"
    s = tune("sac", TASK, trials=2, timesteps=120, out=out, eval_episodes=1,
             n_evaluations=2, startup=1, command="python -m agents.tune ...")
    assert s["states"]["COMPLETE"] == 2
    rows = list(csv.DictReader(open(out / "trials.csv")))
    assert [r["state"] for r in rows] == ["COMPLETE", "COMPLETE"]
    assert all(len(r["evaluations"].split()) == 2 for r in rows)
    best = yaml.safe_load((out / "best.yml").read_text())["sac"][TASK]
    sampled = json.loads(rows[s["best"]["number"]]["hyperparams"])
    # the shipped entry with the best trial's values on top, readable by agents.train
    assert best == {**default_hyperparams("sac", TASK), **sampled}
    assert best["gradient_steps"] == best["train_freq"]
    assert float(rows[s["best"]["number"]]["value"]) == pytest.approx(
        max(float(r["value"]) for r in rows), abs=1e-3)
    info = json.loads((out / "tune.json").read_text())
    assert info["command"] == "python -m agents.tune ..." and info["git_commit"] is not False
    # the journal keeps the study: a rerun adds trials to it
    s2 = tune("sac", TASK, trials=1, timesteps=120, out=out, eval_episodes=1,
              n_evaluations=1, startup=1)
    assert s2["states"]["COMPLETE"] == 3
    assert len(list(csv.DictReader(open(out / "trials.csv")))) == 3


@pytest.mark.parametrize("argv, message", [
    (["--trials", "0"], "trials must be an integer >= 1, got 0"),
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
