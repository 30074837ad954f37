"""``python -m uhs_lab report DIR``: figures (PNG) and ``REPORT.md`` from a results
directory written by the experiment runner."""

from __future__ import annotations

import math
import os
import platform
from collections import defaultdict
from pathlib import Path

import numpy as np

from uhs_gym.metrics import monte_carlo_summary
from uhs_lab.experiments import compact
from uhs_lab.experiments.claims import Claim, Experiment
from uhs_lab.experiments.digest import read_digest, recorded_share, share_record, write_digest
from uhs_lab.experiments.figures import draw_figures, table_figures
from uhs_lab.experiments.rule2 import REFERENCE_FAILS, VERDICT_RULE, WORSE_THAN_FIGURE
from uhs_lab.experiments.store import ResultsStore, code_version, set_aside
from uhs_lab.experiments.studies import EXPERIMENTS
from uhs_lab.experiments.sweep import read_coverage, read_table
from uhs_lab.experiments.traces import (
    WORLD_KEYS,
    natural,
    scrub_traces,
    without_traces,
    world_key,
)
from uhs_lab.experiments.verdicts import Judgement, Verdict


def _nees_cell(rows: list[dict]) -> str:
    """Mean NEES over the runs: ``∞`` when some steps' NEES was infinite (a singular
    covariance) — never dropped from the mean — with the share of such steps and the mean
    over the finite ones beside it."""
    shares = [r.get("nees_nonfinite_share") for r in rows
              if r.get("nees_nonfinite_share") is not None]
    share = float(np.mean(shares)) if shares else 0.0
    finite = _fmt(*_column(rows, "mean_nees"), 2)
    if share > 0:
        return f"∞ ({100 * share:.2g} % of steps ∞; finite steps {finite})"
    return finite


def _column(rows: list[dict], key: str) -> tuple[float, float]:
    """Monte Carlo mean and 95 % half-width of ``key`` over ``rows`` (missing: NaN)."""
    return monte_carlo_summary(np.array([r.get(key) if r.get(key) is not None else np.nan
                                         for r in rows], dtype=float))


def _trajectory_table(sub: list[dict]) -> list[str]:
    """APE / RPE (evo) per configuration, for runs that have them (recorded data)."""
    if not any(r.get("ape_rmse") is not None for r in sub):
        return []
    out = ["", "Trajectory errors (evo): APE RMSE without alignment and after a rigid "
           "Umeyama alignment; RPE over 10 m of driving (translation, rotation; needs the "
           "reference's headings).", "",
           "| configuration | APE [m] | APE aligned [m] | RPE trans [m] | RPE rot [deg] |",
           "|---|---|---|---|---|"]
    for lab in sorted(dict.fromkeys(r["label"] for r in sub), key=natural):
        ok = [r for r in sub if r["label"] == lab and r.get("status") == "ok"]

        def col(k, rows_=ok):
            return _column(rows_, k)

        out.append(f"| {lab} | {_fmt(*col('ape_rmse'))} | {_fmt(*col('ape_rmse_aligned'))} | "
                   f"{_fmt(*col('rpe_trans_rmse'))} | {_fmt(*col('rpe_rot_rmse'), 2)} |")
    return out


def _fmt(mean: float, half: float, digits: int = 3) -> str:
    if not math.isfinite(mean):
        return "—"
    if abs(mean) >= 1e4:  # diverged NEES: magnitude is what matters
        return f"{mean:.2e} ± {half:.1e}" if math.isfinite(half) else f"{mean:.2e}"
    return f"{mean:.{digits}f} ± {half:.{digits}f}" if math.isfinite(half) else f"{mean:.{digits}f}"


#: the verdict of every claim of a small-scale run
SMOKE = "smoke test, no verdict"
#: the verdict of a claim that reads configurations with runs missing
INTERIM = Judgement("", Verdict.NOT_RUN, "interim: runs missing")


def _interim_text(cov: dict) -> str:
    """What an interim experiment lacks: stored of planned runs, and per incomplete
    configuration its stored of planned seeds."""
    parts = [f"{lab} {c['stored']}/{c['planned']}"
             for lab, c in sorted(cov["incomplete"].items(), key=lambda kv: natural(kv[0]))]
    return (f"{cov['stored']} of {cov['planned']} planned runs stored; configurations with "
            f"runs missing (stored/planned seeds): {', '.join(parts)}")


def _smoother_runs(rows, columns: tuple[str, ...]) -> dict[tuple, list[float]]:
    """The iSAM2 smoother's RMSE per (reference key, seed)."""
    acc: dict[tuple, list[float]] = defaultdict(list)
    for r in rows:
        if str(r.get("filter")) == "isam2" and r.get("status") == "ok":
            acc[(world_key(r, columns), r.get("seed"))].append(float(r["position_rmse"]))
    return acc


def smoother_reference(rows, columns: tuple[str, ...] = WORLD_KEYS) -> dict[tuple, float]:
    """Mean position RMSE of the iSAM2 smoother's runs per world (``columns``: see
    :func:`~uhs_lab.experiments.traces.world_key`; the report's accuracy yardstick,
    filters' RMSE are shown as a ratio to it)."""
    acc: dict[tuple, list[float]] = defaultdict(list)
    for (world, _), v in _smoother_runs(rows, columns).items():
        acc[world] += v
    return {w: float(np.mean(v)) for w, v in acc.items()}


def smoother_ratio(rows, label: str, columns: tuple[str, ...] = WORLD_KEYS
                   ) -> tuple[float, float]:
    """Mean and 95 % half-width over seeds of ``label``'s RMSE divided by the iSAM2
    smoother's with the same reference key (``columns``) and seed (the same noise draws);
    NaN without pairs. A seed with two smoother runs under one key has no ratio: the key
    does not say which is the reference."""
    smooth = {k: v[0] for k, v in _smoother_runs(rows, columns).items() if len(v) == 1}
    ratios = [float(r["position_rmse"]) / smooth[(world_key(r, columns), r["seed"])]
              for r in rows if r.get("label") == label and r.get("status") == "ok"
              and str(r.get("filter")) != "isam2"
              and smooth.get((world_key(r, columns), r.get("seed")), 0) > 0]
    return monte_carlo_summary(np.array(ratios, dtype=float))


def _dataset_summary(sub: list[dict]) -> list[str]:
    """Dead reckoning per odometry model, mean landmarks mapped per configuration and the
    shared odometry calibration of a real-data experiment (empty for simulations)."""
    lines: list[str] = []
    dead = [r for r in sub if r.get("dead_reckoning_rmse") is not None]
    if not dead:
        return lines
    by_label: dict[str, list[float]] = {}
    for r in sorted(sub, key=lambda r: natural(r["label"])):
        if r.get("mapped") is not None:
            by_label.setdefault(r["label"], []).append(float(r["mapped"]))
    mapped = ", ".join(f"{lab} {np.mean(v):.0f}" for lab, v in by_label.items())
    odo = {}
    for r in dead:  # calibrated runs record their odometry correction
        key = "calibrated odometry" if r.get("odo_speed_scale") is not None else \
            "raw odometry"
        odo.setdefault(key, []).append(float(r["dead_reckoning_rmse"]))
    dr = ", ".join(f"{k} {np.mean(v):.3f} m" for k, v in sorted(odo.items()))
    lines += ["", f"Dead reckoning (odometry alone) over the same span, RMSE against "
              f"the reference: {dr}. Landmarks in the final map (mean over seeds): "
              f"{mapped}."]
    cal = next((r for r in dead if r.get("odo_speed_scale") is not None), None)
    if cal is not None:
        lines += ["", f"Odometry calibration (shared by every filter): speed x "
                  f"{cal['odo_speed_scale']:.4f}, steering x {cal['odo_steer_scale']:.4f} "
                  f"+ {math.degrees(cal['odo_steer_offset']):.3f}°, white noise "
                  f"σ_v {cal['odo_sigma_v']:.3f} m/s, σ_steer "
                  f"{math.degrees(cal['odo_sigma_steer']):.2f}°."]
    return lines


def claim_code_note(claim, sub: list[dict], current: str) -> str:
    """Which code made the runs a judged ``claim`` reads, when not all of them are this
    code's (``""`` then): the verdict of a partly recomputed experiment can rest on runs
    of earlier code, or on a mix of both."""
    labels = set(claim.reads(dict.fromkeys(r["label"] for r in sub)))
    read = [r for r in sub if r["label"] in labels]
    older = sum(str(r.get("code_version") or "") != current for r in read)
    if not read or not older:
        return ""
    if older == len(read):
        return f"on runs of earlier code: {older} of {len(read)}"
    return f"on runs of mixed code: {older} of {len(read)} by earlier code"


def _claims_table(exp: Experiment, sub: list[dict], in_band: dict[str, float],
                  incomplete: dict, current: str = ""
                  ) -> tuple[list[str], list[tuple[str, str, str]]]:
    """The claims' table lines and ``(experiment, claim, shown verdict)`` of ``exp`` on its
    rows ``sub``; a claim that reads an ``incomplete`` configuration is not judged unless
    its complete parts already decide it (:meth:`Claim.judge_early`). With
    ``current`` (this code's version), a verdict resting on earlier code's runs says so."""
    kind = "claim" if exp.kind == "real_data" else "thesis claim"
    lines = ["", f"| {kind} | measured | verdict |", "|---|---|---|"]
    verdicts = []
    # the NEES band share is a property of the label's runs together
    rows = [dict(r, nees_in_band=in_band.get(r["label"])) for r in sub]
    for claim in exp.claims:
        waiting = sorted(claim.reads(incomplete), key=natural)
        measured, shown = _judged(claim, rows, incomplete, waiting)
        # an early verdict reads the complete configurations only
        read = [r for r in sub if r["label"] not in waiting]
        note = claim_code_note(claim, read, current) if current and shown != INTERIM.text \
            else ""
        shown = f"**{shown}**" + (f" ({note})" if note else "")
        lines.append(f"| {claim.text} | {measured} | {shown} |")
        verdicts.append((exp.name, claim.text, shown))
    return lines, verdicts


def _judged(claim: Claim, rows: list[dict], incomplete: dict, waiting: list[str]
            ) -> tuple[str, str]:
    """A claim's measured text and shown verdict: judged, decided early, or interim."""
    try:
        early = claim.judge_early(rows, incomplete) if waiting else None
        if waiting and early is None:
            more = f" and {len(waiting) - 4} more" if len(waiting) > 6 else ""
            measured = f"waits for {', '.join(waiting[:4] if more else waiting)}{more}"
            if so_far := claim.judged_parts(rows, incomplete):
                measured += f"; its complete parts so far: {so_far}"
            return measured, INTERIM.text
        j = early or claim.judge(rows)
        return j.measured, j.text
    except Exception as exc:  # missing configurations in a partial run
        return f"not judged ({type(exc).__name__}: {exc})", "—"


def _band_shares(out: Path, name: str, sub: list[dict], earlier: dict
                 ) -> tuple[dict[str, float], list[dict], dict]:
    """The NEES-band share per label — from the compact traces (:mod:`.compact`: made
    from the full traces where those are here, and written to ``OUT/traces/``; else the
    committed ones), else from the digest's ``earlier`` entry of the same runs — the runs
    without full traces, and the new digest entry."""
    usable = {str(r.get("entry") or r["key"]) for r in sub if r.get("status") == "ok"}
    full = compact.build_compact(out, sub)
    runs = {e: c for e, c in {**compact.read_compact(out, name), **full}.items()
            if e in usable}
    if full:
        compact.write_compact(out, name, runs)
    in_band = compact.nees_in_band(sub, runs)
    absent = without_traces(out, sub)
    from_digest = False
    for lab in dict.fromkeys(r["label"] for r in absent):
        share = recorded_share(earlier, lab, sub)
        if lab not in in_band and share is not None:
            in_band[lab] = share
            from_digest = True
    source = ("computed by the report from the compact traces (traces/), made from the "
              "runs' traces" if full else "computed by the report from the committed "
              "compact traces (traces/)")
    record = {"nees_in_band": {lab: share_record(v, lab, sub)
                               for lab, v in sorted(in_band.items())},
              "source": earlier.get("source", "") if from_digest else source}
    cal = _band_calibration(sub, runs) or (earlier.get("band_calibration") if from_digest
                                           else None)
    if cal:
        record["band_calibration"] = cal
    return in_band, absent, record


def _band_calibration(sub: list[dict], runs: dict) -> dict | None:
    """How often a consistent filter passes the band rule here: the scan-to-scan
    correlation of the iSAM2 reference's runs (the first reference configuration with
    compact traces) and :func:`~uhs_lab.experiments.rule2.band_pass_rate` for its runs
    and scans."""
    from uhs_lab.experiments.rule2 import band_pass_rate

    for lab in sorted(dict.fromkeys(r["label"] for r in sub if r.get("filter") == "isam2"),
                      key=natural):
        series = [runs[e]["nees"] for e in (str(r.get("entry") or r["key"]) for r in sub
                                             if r["label"] == lab and r.get("status") == "ok")
                  if e in runs]
        if len(series) < 2:
            continue
        rho = compact.scan_correlation(series)
        if not math.isfinite(rho):
            continue
        scans = min(len(s) for s in series)
        rate, share = band_pass_rate(len(series), scans, rho, trials=200)
        return {"reference": lab, "rho": round(rho, 4), "runs": len(series), "scans": scans,
                "pass_rate": rate, "mean_share": round(share, 4)}
    return None


def _absent_text(absent: list[dict], sub: list[dict], in_band: dict[str, float],
                 kept: list[str]) -> str:
    """What the report of an experiment shows for runs whose traces are not here."""
    labels = sorted(dict.fromkeys(r["label"] for r in absent), key=natural)
    # recorded data has no true pose, hence no NEES to take from the digest
    with_nees = [lab for lab in labels if any(r.get("mean_nees") is not None
                                              for r in absent if r["label"] == lab)]
    recorded = [lab for lab in with_nees if lab in in_band]
    n_ok = sum(r.get("status") == "ok" for r in sub)
    more = f" and {len(labels) - 4} more" if len(labels) > 6 else ""
    shown = ", ".join(labels[:4] if more else labels) + more
    return (f"**Traces absent** for {len(absent)} of {n_ok} runs ({shown}): their rows "
            "come from the committed `results.csv`, their traces were not committed. "
            + (f"NEES-in-band shares: {len(recorded)} of these {len(with_nees)} "
               "configurations from their committed compact traces (`traces/`) or "
               "`digest.json` (computed from the same runs when their traces were "
               f"present), {len(with_nees) - len(recorded)} shown as —. "
               if with_nees else "")
            + (f"Figures over time and maps: the {len(kept)} drawn from the traces "
               "before, not redrawn (they show the runs of that time)."
               if kept else "Figures over time and maps: not drawn."))


def code_versions_text(sub: list[dict], current: str) -> str:
    """Which code made an experiment's runs: this code's version, or the earlier ones a
    ``--reuse-stale`` call took (their results can differ from this code's)."""
    counts: dict[str, int] = defaultdict(int)
    for r in sub:
        counts[str(r.get("code_version") or "unknown")] += 1
    if set(counts) == {current}:
        return f"Code: every run made by this code (version `{current}`)."
    older = ", ".join(f"`{v}` {n}" for v, n in sorted(counts.items(), key=lambda kv: -kv[1])
                      if v != current)
    mine = counts.get(current, 0)
    return (f"**Code: {len(sub) - mine} of {len(sub)} runs were made by earlier code "
            f"versions** ({older}; this code is `{current}`, {mine} runs), reused with "
            "`--reuse-stale`: where a later change altered results they are not this "
            "code's (see the results folder's README).")


#: the report's preamble: what its numbers are, the verdict rule, the spread factor
PREAMBLE = (
    "Each number is a Monte Carlo mean ± the half-width of its 95 % confidence "
    "interval over the runs (seeds) of that configuration. *NEES in band*: the share "
    "of scans (every 0.2 s) at which the pose NEES averaged over the runs lies inside "
    "its 95 % chi-square band (3 dof; about 95 % for a consistent filter), computed "
    "from the compact traces committed in `traces/`. *mean NEES* is ∞ "
    "when some step's NEES was infinite (a singular pose covariance), with the share "
    "of such steps and the mean over the finite ones beside it. *NIS/dof*: the "
    "normalised innovation squared per degree of freedom over the run (1 for a "
    "consistent filter). *run time*: the runs' summed wall time, one core each.", "",
    VERDICT_RULE, "",
    "**Small-sample spread factor**: HybridSLAM and UHS scale the particle spread in "
    "a submap's pose covariance by n_e / (n_e − 4), n_e the effective number of "
    "independent particles (`spread_correction`, on by default in the hybrids). It "
    "was added after NEES results were seen, so every consistency claim reports the "
    "hybrids with and without it (labels ending `/nospread`).", "")


def _preamble() -> list[str]:
    import numpy
    import scipy

    return ["# uhs-gym: reproducing the thesis' Chapter 5", "",
            f"Machine: {platform.platform()}, {os.cpu_count()} CPUs; Python "
            f"{platform.python_version()}, numpy {numpy.__version__}, scipy "
            f"{scipy.__version__}.", *PREAMBLE]


def _heading(name: str, exp: Experiment | None) -> str:
    if exp is None:
        return f"## {name}"
    if exp.kind == "real_data":
        return f"## {name} (real data, the project's own claims): {exp.description}"
    return f"## {name} (thesis §{exp.section}): {exp.description}"


def _runs_table(sub: list[dict], in_band: dict[str, float],
               reference: tuple[str, ...] = WORLD_KEYS) -> list[str]:
    """One line per configuration, then the runs, seeds and CPU time of the experiment."""
    lines = ["| configuration | runs | failed | position RMSE [m] | final error [m] "
             "| mean NEES | NEES in band | NIS/dof | map RMSE [m] | ms/step | "
             "RMSE / smoother | run time [s] |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for lab in sorted(dict.fromkeys(r["label"] for r in sub), key=natural):
        rr = [r for r in sub if r["label"] == lab]
        ok = [r for r in rr if r.get("status") == "ok"]

        def col(k, rows_=ok):
            return _column(rows_, k)

        ratio = _fmt(*smoother_ratio(sub, lab, reference), 2)
        cpu = sum(float(r.get("run_seconds") or 0.0) for r in rr)
        band = f"{100 * in_band[lab]:.1f} %" if lab in in_band else "—"
        lines.append(f"| {lab} | {len(rr)} | {len(rr) - len(ok)} | "
                     f"{_fmt(*col('position_rmse'))} | {_fmt(*col('final_position_error'))} "
                     f"| {_nees_cell(ok)} | {band} | "
                     f"{_fmt(*col('mean_nis_per_dof'), 2)} | {_fmt(*col('map_rmse'))} | "
                     f"{_fmt(*col('ms_per_step'), 2)} | {ratio} | {cpu:.0f} |")
    cpu_all = sum(float(r.get("run_seconds") or 0.0) for r in sub)
    seeds = sorted({len([r for r in sub if r["label"] == lab]) for lab in
                    dict.fromkeys(r["label"] for r in sub)})
    cpu_text = f"{cpu_all / 3600:.2f} CPU-hours" if cpu_all >= 3600 else \
        f"{cpu_all / 60:.1f} CPU-minutes"
    return lines + ["", f"{len(sub)} runs, {'/'.join(map(str, seeds))} seeds per "
                    f"configuration, {cpu_text} (one core per run). *RMSE / smoother*: the "
                    "per-seed ratio to the iSAM2 smoother in the same world and seed, mean ± "
                    "95 % half-width."]


def _experiment_section(out: Path, name: str, exp: Experiment | None, sub: list[dict],
                        coverage: dict, earlier: dict, current: str, plt
                        ) -> tuple[list[str], list[tuple[str, str, str]], dict | None]:
    """One experiment's section: heading, notes, tables, figures and claims; its
    verdicts and its new digest entry (``None`` without runs)."""
    lines = [_heading(name, exp), ""]
    if exp and exp.notes:
        lines += [exp.notes, ""]
    if not sub:
        table, judged = _claims_table(exp, sub, {}, coverage[name]["incomplete"])
        return (lines + [f"**Not run**: none of its {coverage[name]['planned']} planned runs "
                         "is stored."] + table + [""], judged, None)
    scrub_traces(out, sub)  # unreadable traces are set aside: those runs have none
    in_band, absent, record = _band_shares(out, name, sub, earlier)
    reference = exp.reference_columns if exp else WORLD_KEYS
    lines += _runs_table(sub, in_band, reference) + ["", code_versions_text(sub, current)]
    if cal := record.get("band_calibration"):
        lines += ["", f"*Band rule calibration*: the scan-to-scan correlation of "
                  f"{cal['reference']}'s errors is {cal['rho']:.3f} (from its NEES); a "
                  f"consistent filter with it, {cal['runs']} runs of {cal['scans']} scans, "
                  f"is in its band on {100 * cal['mean_share']:.1f} % of the scans on "
                  f"average and passes the first edition's rule (>= 90 %) in "
                  f"{100 * cal['pass_rate']:.0f} % of 200 simulated trials."]
    lines += _trajectory_table(sub)
    lines += _dataset_summary(sub)
    errors = [r for r in sub if r.get("status") == "error"]
    if errors:
        lines += ["", f"Failed runs: {len(errors)}; first error: `{errors[0].get('error')}`"]
    kept = None
    if absent:
        kept = [f for f in earlier.get("trace_figures", []) if (out / f).exists()]
        lines += ["", _absent_text(absent, sub, in_band, kept)]
    if plt is not None and any(r.get("status") == "ok" for r in sub):
        figs = draw_figures(out, name, sub, plt, in_band, kept)
        record["trace_figures"] = [f for f in figs if f not in table_figures(name)]
        lines += [""] + [f"![{f}]({f})" for f in figs]
    smoke = any(r.get("scale") == "small" for r in sub)
    incomplete = coverage.get(name, {}).get("incomplete") or {}
    judged: list[tuple[str, str, str]] = []
    if exp and incomplete and not smoke:
        # a claim judged on part of its runs could be judged against the wrong
        # reference (e.g. a knee against the largest count that happens to be stored)
        lines += ["", f"**Interim** (`--stored-only`): {_interim_text(coverage[name])}. "
                  "The tables and figures show the stored runs; a claim is judged only "
                  "once every configuration it reads is complete, or once one of its "
                  "comparisons whose configurations are complete does not hold."]
    if exp and smoke:
        lines += ["", "**Smoke test** (`--scale small`: shortened runs, reduced particle "
                  "counts and seeds): the claims are not judged."]
        judged = [(name, claim.text, f"**{SMOKE}**") for claim in exp.claims]
    elif exp:
        table, judged = _claims_table(exp, sub, in_band, incomplete, current)
        lines += table
    return lines + [""], judged, record


def _matplotlib():
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    return plt


def _rows(out: Path) -> tuple[list[dict], list[str]]:
    """The table's rows, and the lines that say so when ``results.csv`` is unreadable or
    absent and the rows are rebuilt from the store's entries (the file is set aside)."""
    path = out / "results.csv"
    try:
        return read_table(out), []
    except FileNotFoundError:
        why = "absent"
    except ValueError as exc:
        set_aside(path, str(exc).removeprefix(f"{path}: "),
                  "the report is built from the store's entries")
        why = "unreadable (set aside as results.csv.corrupt)"
    if not (out / "runs").is_dir():
        raise ValueError(f"{out}: no readable results.csv and no runs/ to rebuild it from")
    rows = ResultsStore(out).all_rows()
    return rows, [f"**The results table was {why}**: these tables are the {len(rows)} "
                  "entries of the store (`runs/`), of every code version; the next "
                  "`experiment` call writes `results.csv` again.", ""]


#: the kinds of verdict the summary counts, in its order: (kind, what it says)
SUMMARY_KINDS = (
    ("holds", "hold"),
    ("worse", "do not hold: worse than the thesis"),
    ("reference", "not comparable: the consistency reference (iSAM2) fails its own band"),
    ("unstated, above", "not comparable: a figure under a set-up the thesis does not state, "
     "measured above it"),
    ("unstated, below", "not comparable: a figure under a set-up the thesis does not state, "
     "measured below it (better)"),
    ("inconclusive", "inconclusive"),
    ("other", "not judged here (not run, interim or smoke test)"))


def verdict_kind(shown: str) -> str:
    """The summary's kind (:data:`SUMMARY_KINDS`) of a claim's shown verdict."""
    text = shown.replace("*", "")
    if text.startswith(Verdict.HOLDS.value):
        return "holds"
    if text.startswith(Verdict.DOES_NOT_HOLD.value):
        return "worse"
    if text.startswith(Verdict.NOT_COMPARABLE.value):
        if REFERENCE_FAILS in text:
            return "reference"
        return "unstated, above" if WORSE_THAN_FIGURE in text else "unstated, below"
    if text.startswith(Verdict.INCONCLUSIVE.value):
        return "inconclusive"
    return "other"


def summary(verdicts: list[tuple[str, str, str]]) -> list[str]:
    """The summary: the claims' counts by kind, then each kind's claims."""
    by: dict[str, list[tuple[str, str, str]]] = defaultdict(list)
    for v in verdicts:
        by[verdict_kind(v[2])].append(v)
    counts = ", ".join(f"{len(by[k])} {what}" for k, what in SUMMARY_KINDS if by[k])
    lines = ["## Summary of claims", "", f"{len(verdicts)} claims: {counts}.", ""]
    for k, what in SUMMARY_KINDS:
        if by[k]:
            lines += [f"**{what[0].upper() + what[1:]}** ({len(by[k])}):", ""]
            lines += [f"* {n}: {t} — {v}" for n, t, v in by[k]] + [""]
    return lines


def write_report(out: str | Path) -> Path:
    """Figures and ``REPORT.md`` for every experiment found in ``out/results.csv``."""
    out = Path(out)
    rows, rebuilt = _rows(out)
    plt = _matplotlib()
    lines = _preamble() + rebuilt
    current = code_version()
    verdicts = []
    digest, new_digest = read_digest(out), {}
    coverage = read_coverage(out)
    order = {n: i for i, n in enumerate(EXPERIMENTS)}  # the thesis' order, not run order
    # experiments with stored runs, and those a --stored-only call planned but has none of
    names = dict.fromkeys([r["experiment"] for r in rows] + [
        n for n, c in coverage.items() if c.get("planned") and n in EXPERIMENTS])
    for name in sorted(names, key=lambda n: (order.get(n, len(order)), n)):
        section, judged, record = _experiment_section(
            out, name, EXPERIMENTS.get(name), [r for r in rows if r["experiment"] == name],
            coverage, digest.get(name, {}), current, plt)
        lines += section
        verdicts += judged
        if record is not None:
            new_digest[name] = record
    lines += summary(verdicts)
    write_digest(out, new_digest)
    path = out / "REPORT.md"
    path.write_text("\n".join(lines) + "\n")
    return path
