"""A run killed midway resumes from its checkpoint and gives the uninterrupted record."""

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from agents import WaypointController
from tests.support import subprocess_env
from uhs_lab import make_slam_env, run_episode
from uhs_lab.experiments import ResultsStore, RunSpec, run_specs
from uhs_lab.experiments.store import TIMING_FIELDS

STEPS = 240


class Interrupting:
    """A controller that raises at its ``at``-th call while ``armed`` (a class attribute,
    so not saved in a checkpoint) and counts its calls."""

    armed = True
    calls = 0

    def __init__(self, inner, at: int):
        self.inner, self.at, self.n = inner, at, 0

    def predict(self, obs, **kw):
        Interrupting.calls += 1
        self.n += 1
        if Interrupting.armed and self.n == self.at:
            raise KeyboardInterrupt("killed")
        return self.inner.predict(obs, **kw)


def _env(name: str = "fastslam1"):
    # particle filters: their random draws must go on from where they were
    return make_slam_env("clusters", filter=name,
                         **({} if name == "ekf" else {"n_particles": 20}))


def _interrupted(ckpt: Path, at: int, seed: int = 3, name: str = "fastslam1"):
    env = _env(name)
    Interrupting.armed = True
    with pytest.raises(KeyboardInterrupt):
        run_episode(env, controller=Interrupting(WaypointController.from_env(env), at),
                    seed=seed, max_steps=STEPS, checkpoint=ckpt, checkpoint_every=0)
    assert ckpt.exists()


@pytest.mark.parametrize("name", ["fastslam1", "uhs", "ekf"])
def test_a_run_killed_midway_resumes_to_the_uninterrupted_record(tmp_path, name):
    env = _env(name)
    ref = run_episode(env, controller=Interrupting(WaypointController.from_env(env), 0),
                      seed=3, max_steps=STEPS)
    ckpt = tmp_path / "run.ckpt"
    _interrupted(ckpt, at=150, name=name)
    Interrupting.armed, Interrupting.calls = False, 0
    rec = run_episode(_env(name), seed=3, max_steps=STEPS, checkpoint=ckpt, checkpoint_every=0)
    # it went on from step 149 (the last save), not from the start
    assert Interrupting.calls == STEPS - 149
    assert rec.summary["resumes"] == 1 and not ckpt.exists()
    assert rec.summary["wall_seconds"] >= rec.summary["resumed_seconds"] > 0
    for k, v in ref.steps.items():
        if k != "step_seconds":
            np.testing.assert_array_equal(rec.steps[k], v, err_msg=k)
    for k, v in ref.final_map.items():
        np.testing.assert_array_equal(rec.final_map[k], v, err_msg=k)
    same = {k: v for k, v in rec.summary.items() if k not in TIMING_FIELDS}
    assert json.dumps(same, sort_keys=True) == json.dumps(
        {k: v for k, v in ref.summary.items() if k not in TIMING_FIELDS}, sort_keys=True)


def test_a_checkpoint_of_other_arguments_or_a_bad_period_is_refused(tmp_path):
    ckpt = tmp_path / "run.ckpt"
    _interrupted(ckpt, at=20, seed=3)
    with pytest.raises(ValueError, match=r"checkpoint .*run\.ckpt.*\{'seed': 3"):
        run_episode(_env(), seed=4, max_steps=STEPS, checkpoint=ckpt)
    assert ckpt.exists()  # kept for the call it belongs to
    for bad in (-1.0, float("nan"), float("inf"), "600"):
        with pytest.raises(ValueError, match="checkpoint_every"):
            run_episode(_env(), seed=3, max_steps=STEPS, checkpoint=ckpt,
                        checkpoint_every=bad)


SPEC_SRC = """
from uhs_lab.experiments import RunSpec
SPEC = RunSpec(experiment="t", label="fastslam1", scenario="clusters", filter="fastslam1",
               n_particles=20, seed=1, max_steps=3000)
"""


@pytest.mark.integration
def test_a_killed_runner_resumes_its_run_from_the_checkpoint(tmp_path):
    ns: dict = {}
    exec(SPEC_SRC, ns)
    spec: RunSpec = ns["SPEC"]
    out = tmp_path / "out"
    script = tmp_path / "runner.py"
    # the runner's filter sleeps 1 ms a step (its results unchanged), so that the run is
    # still going when the first checkpoint is written, on any machine
    script.write_text(SPEC_SRC + textwrap.dedent(f"""
        import time
        import filters
        from uhs_lab.experiments import run_specs, runner
        predict = filters.FastSLAM1.predict
        def slow(self, *args, **kwargs):
            time.sleep(0.001)
            return predict(self, *args, **kwargs)
        filters.FastSLAM1.predict = slow
        runner.CHECKPOINT_EVERY = 0.2
        run_specs([SPEC], {str(out)!r}, progress=False)
    """))
    proc = subprocess.Popen([sys.executable, str(script)], env=subprocess_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    store = ResultsStore(out)
    ckpt = store.checkpoint(spec.key())
    deadline = time.time() + 60
    while time.time() < deadline and not ckpt.exists():
        assert proc.poll() is None, proc.stderr.read().decode()[-2000:]
        time.sleep(0.01)
    time.sleep(0.3)  # a later save: the run is well under way
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert ckpt.exists() and store.load(spec.key()) is None
    stale = store.runs / f"{spec.key()}-000000000000.ckpt"  # another code's, left behind
    stale.write_bytes(b"")
    (row,) = run_specs([spec], out, progress=False)
    assert row["status"] == "ok" and row["resumes"] == 1, row.get("error")
    assert not ckpt.exists() and not stale.exists()
    (ref,) = run_specs([spec], tmp_path / "ref", progress=False)
    assert "resumes" not in ref
    for k, v in ref.items():
        if k not in (*TIMING_FIELDS, "entry"):
            assert row[k] == v or (v != v and row[k] != row[k]), k
    assert row["run_seconds"] > row["resumed_seconds"] > 0
