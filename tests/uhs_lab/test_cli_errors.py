"""Every command line fed its bad arguments: exit status 2, one line naming the argument or
the file, no output created, and no compute started (each call returns in seconds)."""

from __future__ import annotations

import json
import time
import zipfile
from pathlib import Path

import pytest

from tests.support import ROOT

README = str(ROOT / "README.md")  # an existing file, where a folder is wanted


def _zip_without_data(tmp: Path) -> str:
    path = tmp / "nodata.zip"
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("x", "y")
    return str(path)


def _damaged_config(tmp: Path) -> str:
    model = tmp / "m" / "model.zip"
    model.parent.mkdir()
    with zipfile.ZipFile(model, "w") as z:
        z.writestr("data", "{}")
    (model.parent / "config.json").write_text('{"task": ')
    return str(model)


# (command line, what the message names); {tmp} is a fresh folder, {out} a path in it the
# command would create, {file}/{nodata}/{badcfg} fixtures made there
CASES = [
    ("uhs_lab demo --out /proc/nope/x.png", "--out"),
    ("uhs_lab demo --out {tmp}", "--out"),
    ("uhs_lab demo --out {out}.pdf", "--out"),
    ("uhs_lab demo --scenario nope --out {out}.png", "scenario"),
    ("uhs_lab demo --filter magic --out {out}.png", "filter"),
    ("uhs_lab scenarios --seed x", "--seed"),
    ("uhs_lab experiment magic --out {out}", "experiment names"),
    ("uhs_lab experiment loop_closing --out " + README, "--out"),
    ("uhs_lab experiment loop_closing --out /proc/nope/r", "--out"),
    ("uhs_lab experiment loop_closing --runs 0 --out {out}", "runs"),
    ("uhs_lab experiment loop_closing --jobs 0 --out {out}", "jobs"),
    ("uhs_lab experiment loop_closing --only nosuch --out {out}", "only"),
    ("uhs_lab experiment real_acfr --data-dir " + README + " --out {out}", "--data-dir"),
    ("uhs_lab experiment real_acfr --data-dir {tmp}/nodata --out {out}", "--data-dir"),
    ("uhs_lab report {tmp}/nothere", "DIR"),
    ("uhs_lab report {tmp}", "not a results folder"),
    ("uhs_lab bench nosuch", "invalid choice"),
    ("uhs_lab train --resume {tmp}/nosuch/model.zip --out {out}", "does not exist"),
    ("uhs_lab train --resume {nodata} --out {out}", "nodata.zip"),
    ("uhs_lab train --resume {badcfg} --out {out}", "config.json"),
    ("uhs_lab train --out " + README, "is a file"),
    ("uhs_lab train --env-kwargs nojson --out {out}", "--env-kwargs"),
    ("uhs_lab train --env-kwargs [1] --out {out}", "--env-kwargs"),
    ("uhs_lab train --timesteps 0 --out {out}", "timesteps"),
    ("uhs_lab train --filter nosuch --out {out}", "filter"),
    ("uhs_lab train --threads -1 --out {out}", "threads"),
    ("uhs_lab train --hyperparams learning_rate --out {out}", "learning_rate"),
    ("uhs_lab evaluate {tmp}/nosuch.zip", "does not exist"),
    ("uhs_lab evaluate {nodata}", "nodata.zip"),
    ("uhs_lab evaluate {badcfg}", "config.json"),
    ("uhs_lab evaluate --baselines --episodes 0", "--episodes"),
    ("uhs_lab evaluate --episodes 1", "--baselines"),
    ("uhs_lab evaluate --baselines --json /proc/nope/x.json", "--json"),
    ("uhs_lab record --baseline random --out {out}", "--out"),
    ("uhs_lab record --baseline random --every 0 --out {out}.gif", "--every"),
    ("uhs_lab record --baseline random --max-frames 0 --out {out}.gif", "--max-frames"),
    ("uhs_lab record --out {out}.gif", "--baseline"),
    ("uhs_lab tune --out " + README, "--out"),
    ("uhs_gym.dataset_convert acfr {tmp}/nothere {out}", "RAW_DIR"),
    ("uhs_gym.dataset_convert acfr {tmp} " + README, "OUT_DIR"),
]


def _main(module: str):
    if module == "uhs_lab":
        from uhs_lab.cli import main
    else:
        from uhs_gym.dataset_convert import main
    return main


@pytest.mark.parametrize("line, names", CASES, ids=[c[0].split(" --")[0][:60] + f" [{i}]"
                                                     for i, c in enumerate(CASES)])
def test_a_bad_argument_is_exit_2_one_line_no_output_no_compute(line, names, tmp_path,
                                                                 capsys, monkeypatch):
    pytest.importorskip("stable_baselines3", reason="the 'rl' extra")
    monkeypatch.chdir(tmp_path)
    fixtures = {"tmp": str(tmp_path), "out": str(tmp_path / "out"),
                "nodata": _zip_without_data(tmp_path), "badcfg": _damaged_config(tmp_path)}
    before = {p.name for p in tmp_path.iterdir()}
    module, *argv = line.format(**fixtures).split()
    t0 = time.perf_counter()
    with pytest.raises(SystemExit) as exit_:
        _main(module)(argv)
    seconds = time.perf_counter() - t0
    err = capsys.readouterr().err.strip()
    assert exit_.value.code == 2, err
    assert len(err.splitlines()) == 1 and "error:" in err and "Traceback" not in err, err
    assert names in err, err
    assert {p.name for p in tmp_path.iterdir()} == before  # no output folder or file
    assert seconds < 20, seconds  # refused before any compute


def test_debug_shows_the_traceback(tmp_path):
    from uhs_lab.cli import main

    with pytest.raises(ValueError, match="is a file"):
        main(["experiment", "loop_closing", "--out", README, "--debug"])


def test_a_resumed_training_keeps_its_models_settings(tmp_path):
    """``--resume`` takes the model's task, filter, env kwargs and vec-env settings from
    its ``config.json``; an explicit flag overrides one and the new ``config.json`` says
    so (the settings are resolved before anything is trained)."""
    from agents.train import _settings, build_parser

    model = tmp_path / "lc" / "model.zip"
    model.parent.mkdir()
    with zipfile.ZipFile(model, "w") as z:
        z.writestr("data", "{}")
    (model.parent / "config.json").write_text(json.dumps({
        "algo": "sac", "task": "CarLikeSLAM-LoopClose-v0", "filter": "ukf", "n_envs": 1,
        "seed": 3, "env_kwargs": {"decision_period": 4}, "normalize": False,
        "vec_env": "dummy", "eval_freq": 500}))
    parse = build_parser().parse_args
    settings, overrides = _settings(parse(["--resume", str(model)]))
    assert settings == {"algo": "sac", "task": "CarLikeSLAM-LoopClose-v0", "filter": "ukf",
                        "n_envs": 1, "seed": 3, "env_kwargs": {"decision_period": 4},
                        "normalize": False, "vec_env": "dummy", "eval_freq": 500}
    assert overrides == {}
    settings, overrides = _settings(parse(["--resume", str(model), "--filter", "ekf"]))
    assert settings["filter"] == "ekf" and overrides == {"filter": {"model": "ukf",
                                                                    "now": "ekf"}}
    with pytest.raises(ValueError, match="--hyperparams do not apply with --resume"):
        _settings(parse(["--resume", str(model), "--hyperparams", "gamma=0.9"]))
