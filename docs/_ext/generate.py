"""Pages generated from the code at build time (as Gymnasium's ``gen_mds.py`` makes its
environment pages from the env's docstring): the registered environments and their
spaces, the scenario presets, the filter registry, the verdict rule and every command's
``--help``. They are written to ``docs/generated/`` (not committed) before Sphinx reads
the sources, and rewritten only when their text changes."""

from __future__ import annotations

import contextlib
import io
import os
from pathlib import Path

GENERATED = Path(__file__).resolve().parents[1] / "generated"


def _write(name: str, text: str) -> None:
    GENERATED.mkdir(exist_ok=True)
    path = GENERATED / name
    if not path.exists() or path.read_text() != text:
        path.write_text(text)


def _space_rows(space) -> list[str]:
    import gymnasium as gym

    if isinstance(space, gym.spaces.Dict):
        return [f"| `{k}` | {type(s).__name__} | {s.shape} | {s.dtype} |"
                for k, s in space.spaces.items()]
    return [f"| — | {type(space).__name__} | {space.shape} | {space.dtype} |"]


def environments() -> str:
    """The registered ids (raw env and active-SLAM tasks) and each one's spaces."""
    import gymnasium as gym

    import agents  # noqa: F401  (registers the tasks)
    import uhs_gym  # noqa: F401

    ids = sorted(i for i in gym.registry if i.startswith("CarLikeSLAM"))
    lines = ["| id | entry point | max episode steps |", "|---|---|---|"]
    for i in ids:
        spec = gym.spec(i)
        lines.append(f"| `{i}` | `{spec.entry_point}` | {spec.max_episode_steps or '—'} |")
    for i in ids:
        env = gym.make(i)
        try:
            lines += ["", f"### `{i}`", "",
                      f"Action space: `{env.action_space}`", "",
                      "| observation key | space | shape | dtype |", "|---|---|---|---|",
                      *_space_rows(env.observation_space)]
        finally:
            env.close()
    return "\n".join(lines) + "\n"


def scenarios() -> str:
    from uhs_gym.scenarios import list_scenarios, make_scenario

    lines = ["| name | landmarks | arena [m] | route [m] | range [m] | speed [m/s] | what |",
             "|---|---|---|---|---|---|---|"]
    for name in list_scenarios():
        s = make_scenario(name, seed=0)
        w, h = s.size
        lines.append(f"| `{name}` | {s.n_landmarks} | {w:.0f} x {h:.0f} | "
                     f"{s.route_length:.0f} | {s.sensor.max_range:.0f} | "
                     f"{s.cruise_speed:.1f} | {s.description} |")
    return "\n".join(lines) + "\n"


def filter_table() -> str:
    import filters
    from filters.registry import filter_class

    lines = ["| name | class | what |", "|---|---|---|"]
    for name in filters.available():
        try:
            cls = filter_class(name)
        except ImportError:  # an optional dependency (gtsam)
            continue
        doc = (cls.__doc__ or "").strip().split("\n\n")[0].replace("\n", " ")
        lines.append(f"| `{name}` | `{cls.__module__}.{cls.__name__}` | {doc} |")
    return "\n".join(lines) + "\n"


def verdict_rule() -> str:
    from uhs_lab.experiments.rule2 import VERDICT_RULE as SECOND
    from uhs_lab.experiments.verdicts import CONSISTENT_SHARE, VERDICT_RULE

    return (SECOND + "\n\n"
            f"Band threshold: `CONSISTENT_SHARE = {CONSISTENT_SHARE}`.\n\n"
            "The first edition's rule (the committed `examples/results/thesis_ch5/REPORT.md` "
            "was judged by it): " + VERDICT_RULE.removeprefix("**Verdict rule** ") + "\n")


def experiments() -> str:
    """Every study: its kind, the thesis section, what it runs, seeds per configuration."""
    from uhs_lab.experiments import EXPERIMENTS

    lines = ["| experiment | kind | thesis | what | seeds | claims |", "|---|---|---|---|---|---|"]
    for name, e in EXPERIMENTS.items():
        lines.append(f"| `{name}` | {e.kind.replace('_', ' ')} | {e.section or '—'} | "
                     f"{e.description} | {e.runs} | {len(e.claims)} |")
    return "\n".join(lines) + "\n"


def results_summary() -> str:
    """The committed reports' verdict summaries, as they stand (each report's last
    section)."""
    root = GENERATED.parents[1] / "examples" / "results"
    parts = []
    for folder in ("thesis_ch5_2nd", "thesis_ch5", "real_data"):
        if not (root / folder / "REPORT.md").exists():
            continue
        text = (root / folder / "REPORT.md").read_text()
        summary = text.split("## Summary of claims", 1)[1].strip()
        parts += [f"### `examples/results/{folder}/REPORT.md`", "", summary, ""]
    return "\n".join(parts)


COMMANDS = ("scenarios", "demo", "experiment", "report", "bench", "train", "evaluate",
            "record", "tune")


def cli_help() -> str:
    from uhs_lab import cli

    os.environ["COLUMNS"] = "100"
    parts = []
    for args in ((), *((c,) for c in COMMANDS)):
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf), contextlib.suppress(SystemExit):
            cli.main([*args, "--help"])
        title = " ".join(("python -m uhs_lab", *args))
        parts += [f"## `{title}`", "", "```text", buf.getvalue().rstrip(), "```", ""]
    return "\n".join(parts)


PAGES = {"environments.md": environments, "scenarios.md": scenarios,
         "filters.md": filter_table, "verdict_rule.md": verdict_rule, "cli.md": cli_help,
         "experiments.md": experiments, "results_summary.md": results_summary}


def generate(app=None) -> None:
    for name, make in PAGES.items():
        _write(name, make())


def setup(app):
    app.connect("builder-inited", generate)
    return {"parallel_read_safe": True, "version": "1"}
