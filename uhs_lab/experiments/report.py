"""``python -m uhs_lab report DIR``: figures (PNG) and ``REPORT.md`` from a results
directory written by the experiment runner."""

from __future__ import annotations

import math
import os
import platform
from collections import defaultdict
from pathlib import Path

import numpy as np

from uhs_gym.metrics import chi2_band, monte_carlo_summary
from uhs_lab.experiments.definitions import EXPERIMENTS
from uhs_lab.experiments.digest import read_digest, recorded_share, share_record, write_digest
from uhs_lab.experiments.store import code_version
from uhs_lab.experiments.sweep import read_coverage, read_table


def _trace_file(out: Path, row: dict) -> Path:
    """The ``.npz`` of a row (named by its store entry; older folders: by its key)."""
    return out / "runs" / f"{row.get('entry') or row['key']}.npz"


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
    for lab in sorted(dict.fromkeys(r["label"] for r in sub), key=_natural):
        ok = [r for r in sub if r["label"] == lab and r.get("status") == "ok"]

        def col(k, rows_=ok):
            return _column(rows_, k)

        out.append(f"| {lab} | {_fmt(*col('ape_rmse'))} | {_fmt(*col('ape_rmse_aligned'))} | "
                   f"{_fmt(*col('rpe_trans_rmse'))} | {_fmt(*col('rpe_rot_rmse'), 2)} |")
    return out


def _natural(label: str):
    """Sort key: numbers inside labels compare as numbers (fastslam2/30 < /100)."""
    import re

    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", str(label))]


def _fmt(mean: float, half: float, digits: int = 3) -> str:
    if not math.isfinite(mean):
        return "—"
    if abs(mean) >= 1e4:  # diverged NEES: magnitude is what matters
        return f"{mean:.2e} ± {half:.1e}" if math.isfinite(half) else f"{mean:.2e}"
    return f"{mean:.{digits}f} ± {half:.{digits}f}" if math.isfinite(half) else f"{mean:.{digits}f}"


def _traces(out: Path, rows, key: str) -> dict[str, list[np.ndarray]]:
    by_label: dict[str, list[np.ndarray]] = defaultdict(list)
    for r in rows:
        f = _trace_file(out, r)
        if r.get("status") == "ok" and f.exists():
            with np.load(f) as d:
                if key in d.files:
                    by_label[r["label"]].append(d[key])
    return by_label


def _without_traces(out: Path, rows) -> list[dict]:
    """The usable runs whose traces are not in ``out/runs/`` (restored from the table)."""
    return [r for r in rows if r.get("status") == "ok" and not _trace_file(out, r).exists()]


def _nees_in_band(out: Path, rows) -> dict[str, float]:
    """Per label whose usable runs all have their traces: the share of steps (after the
    first scan) at which the Monte Carlo average pose NEES lies inside its 95 % chi-square
    band (3 dof, ``runs`` runs)."""
    share = {}
    partial = {r["label"] for r in _without_traces(out, rows)}
    for lab, series in _traces(out, rows, "nees").items():
        if lab in partial:
            continue
        n = min(len(s) for s in series)
        if n <= 8:
            continue
        m = np.mean([s[8:n] for s in series], axis=0)
        lo, hi = chi2_band(3, len(series))
        share[lab] = float(np.mean((m >= lo) & (m <= hi)))
    return share


def _figures(out: Path, name: str, rows, plt, in_band: dict[str, float],
             kept: list[str] | None = None) -> list[str]:
    """The experiment's figures (PNG names in ``out``). ``kept``: when some runs' traces
    are absent, the figures drawn from traces are not redrawn — these earlier ones are
    shown instead; the figures drawn from the table are redrawn either way."""
    figs = []
    labels = sorted(dict.fromkeys(r["label"] for r in rows), key=_natural)
    # RMSE per configuration, with 95 % intervals
    fig, ax = plt.subplots(figsize=(max(4, 0.9 * len(labels) + 2), 3.2))
    stats = [monte_carlo_summary(np.array([r["position_rmse"] for r in rows
                                           if r["label"] == lab and r.get("status") == "ok"],
                                          dtype=float)) for lab in labels]
    ax.bar(range(len(labels)), [s[0] for s in stats],
           yerr=[0 if not math.isfinite(s[1]) else s[1] for s in stats], capsize=3)
    ax.set_xticks(range(len(labels)), labels, rotation=30, ha="right", fontsize=8)
    ax.set_ylabel("position RMSE [m]")
    ax.set_title(name)
    fig.tight_layout()
    figs.append(f"{name}_rmse.png")
    fig.savefig(out / figs[-1], dpi=100)
    plt.close(fig)
    if kept is not None:
        figs += kept
    elif any(_trace_file(out, r).exists() for r in rows):
        figs += _trace_figures(out, name, rows, plt)
    else:  # a folder without traces (none computed here, none kept): the table's figures
        return figs
    if name in ("loop_size", "loop_size_extension"):
        figs.append(_size_figure(out, name, rows, plt, in_band, "area" if name == "loop_size"
                                 else "side"))
    if name == "particle_sweep":
        fig, (a1, a2) = plt.subplots(1, 2, figsize=(8, 3.2))
        for f in ("fastslam1", "fastslam2", "hybrid", "uhs"):
            sub = [r for r in rows if r["filter"] == f and r.get("status") == "ok"]
            ns = sorted({int(r["n_particles"]) for r in sub})
            if not ns:
                continue
            a1.plot(ns, [np.mean([r["position_rmse"] for r in sub if r["n_particles"] == n])
                         for n in ns], marker="o", label=f)
            a2.plot(ns, [np.mean([r["ms_per_step"] for r in sub if r["n_particles"] == n])
                         for n in ns], marker="o", label=f)
        for a, y in ((a1, "position RMSE [m]"), (a2, "ms per step")):
            a.set_xscale("log")
            a.set_xlabel("particles")
            a.set_ylabel(y)
            a.legend(fontsize=7)
        fig.tight_layout()
        figs.append(f"{name}_particles.png")
        fig.savefig(out / figs[-1], dpi=100)
        plt.close(fig)
    return figs


def _trace_figures(out: Path, name: str, rows, plt) -> list[str]:
    """Position error and NEES over time (Monte Carlo mean, NEES with its 95 % band) and
    the path or map figure: the figures drawn from the runs' traces."""
    figs = []
    for group, sub in _line_groups(rows).items():
        fname = _time_figure(out, name, sub, plt, group)
        if fname is not None:
            figs.append(fname)
    paths = _traces(out, rows, "est_xy")
    if paths:
        figs.append(_path_figure(out, name, rows, paths, plt))
    elif (fig_name := _map_figure(out, name, rows, plt)) is not None:
        figs.append(fig_name)
    return figs


def _size_figure(out: Path, name: str, rows, plt, in_band: dict[str, float],
                 key: str) -> str:
    """Fig. 5.21: position RMSE (mean, 95 % interval) and the share of steps with the
    average NEES in its band, against the loop's area [m²] or side [m], one line per
    filter variant."""
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(9, 3.4))
    variants = dict.fromkeys("/".join(p for i, p in enumerate(r["label"].split("/")) if i != 1)
                             for r in rows)
    for v in variants:
        name_, _, suffix = v.partition("/")
        sub = [r for r in rows if r.get("status") == "ok" and r["label"].split("/")[0] == name_
               and "/".join(r["label"].split("/")[2:]) == suffix and r.get(key)]
        xs = sorted({float(r[key]) for r in sub})
        if not xs:
            continue
        labs = [next(r["label"] for r in sub if float(r[key]) == x) for x in xs]
        st = [monte_carlo_summary(np.array([r["position_rmse"] for r in sub
                                            if r["label"] == lab], dtype=float)) for lab in labs]
        a1.errorbar(xs, [m for m, _ in st], yerr=[h if math.isfinite(h) else 0 for _, h in st],
                    marker="o", capsize=2, lw=1, label=v)
        a2.plot(xs, [100 * in_band.get(lab, math.nan) for lab in labs], marker="o", lw=1,
                label=v)
    unit = "loop area [m²]" if key == "area" else "loop side [m]"
    a1.set_xlabel(unit)
    a1.set_ylabel("position RMSE [m]")
    a2.set_xlabel(unit)
    a2.set_ylabel("steps with average NEES in its 95 % band [%]")
    a2.axhline(90, color="k", ls="--", lw=0.8, label="consistent (90 %)")
    a1.legend(fontsize=7)
    a2.legend(fontsize=7)
    a1.set_title(f"{name}: RMSE vs {key}", fontsize=9)
    a2.set_title(f"{name}: consistency vs {key}", fontsize=9)
    fig.tight_layout()
    fname = f"{name}_vs_{key}.png"
    fig.savefig(out / fname, dpi=100)
    plt.close(fig)
    return fname


def _line_groups(rows, most: int = 8) -> dict[str, list]:
    """Rows split so that no time figure has too many curves: all together when at most
    ``most``; else the first of these that gives 2-12 figures of at most ``most`` lines:
    one per setting without the filter and particle count (``mixture/true``, ``known``:
    one line per filter), one per setting with the count (``600/nospread``), one per
    filter (``uhs``: its counts, up to 12 lines). Keys: ``""`` (one figure) or the
    group's name."""
    labels = list(dict.fromkeys(r["label"] for r in rows))
    if len(labels) <= most:
        return {"": rows}

    def setting(r, numbers: bool):
        parts = [p for p in str(r["label"]).split("/") if p != str(r.get("filter"))
                 and (numbers or not p.isdigit())]
        return "/".join(parts) or "all"

    ways = ((lambda r: setting(r, False), most), (lambda r: setting(r, True), most),
            (lambda r: str(r.get("filter")), 12))
    for key, limit in ways:
        groups: dict[str, list] = {}
        for r in rows:
            groups.setdefault(key(r), []).append(r)
        sizes = [len({r["label"] for r in g}) for g in groups.values()]
        if 1 < len(groups) <= 12 and max(sizes) <= limit:
            return groups
    return {"": rows}


def _dead_reckoning_curves(ax, rows, dead, times) -> dict:
    """Dead reckoning's mean error: the same in every configuration of one world (the
    filter changes neither the trajectory nor the odometry), so one grey curve per world
    (three at most); returns the worlds drawn."""
    worlds = {}
    for lab in sorted(dead, key=_natural):
        w = world_key(next(r for r in rows if r["label"] == lab))
        if w not in worlds and np.all(np.isfinite(np.concatenate(dead[lab]))):
            worlds[w] = lab
    for i, lab in enumerate(list(worlds.values())[:3]):
        n = min(len(s) for s in dead[lab])
        ax.plot(times[lab][0][:n], np.mean([s[:n] for s in dead[lab]], axis=0), ":",
                color=str(0.2 + 0.25 * i), lw=1,
                label="dead reckoning" + (f" ({lab})" if len(worlds) > 1 else ""))
    return worlds


def _nis_curve(ax, t, nis, nis_dof, n: int, color) -> float:
    """Per scan where every run had innovations: the runs' NIS summed over their dof
    (dots); returns the median dof a scan (for the band)."""
    v = np.array([np.nan_to_num(s[:n]) for s in nis])
    d = np.array([s[:n] for s in nis_dof])
    scan = (d > 0).all(axis=0)
    dof = d[:, scan].sum(axis=0)
    ax.plot(t[scan], v[:, scan].sum(axis=0) / dof, ".", ms=1.5, color=color)
    return float(np.median(dof)) if dof.size else math.nan


def _nis_band(ax, dofs: list[float]) -> None:
    """The two-sided 95 % band of NIS per dof at the median pooled dof a scan."""
    from scipy.stats import chi2

    dof = float(np.nanmedian(dofs)) if dofs else math.nan
    if math.isfinite(dof):
        lo, hi = chi2.ppf([0.025, 0.975], dof) / dof
        ax.axhline(lo, color="k", ls="--", lw=0.8)
        ax.axhline(hi, color="k", ls="--", lw=0.8,
                   label=f"95% band (median {dof:.0f} dof a scan, all runs)")
        ax.legend(fontsize=7)
    ax.set_ylabel("NIS / dof (runs pooled)")
    ax.set_yscale("log")


def _time_figure(out: Path, name: str, rows, plt, group: str = "") -> str | None:
    """Monte Carlo mean position and heading error over time with the filters' own mean
    2-sigma bounds (dashed, same colour), and the mean NEES with its 95 % chi-square band.
    Recorded data has no true pose, hence no heading error or NEES: position panel only."""
    err = _traces(out, rows, "position_error")
    if not err:
        return None
    head = _traces(out, rows, "orientation_error")
    std = _traces(out, rows, "pose_std")
    nees = _traces(out, rows, "nees")
    times = _traces(out, rows, "time")
    dead = _traces(out, rows, "dead_reckoning_error")
    nis, nis_dof = _traces(out, rows, "nis"), _traces(out, rows, "nis_dof")
    nis = {lab: v for lab, v in nis.items() if lab in nis_dof
           and any(np.nansum(d) > 0 for d in nis_dof[lab])}
    panels = 1 + bool(head) + bool(nees) + bool(nis)
    fig, axes = plt.subplots(panels, 1, figsize=(6.5, 2.4 * panels + 0.6), sharex=True,
                             squeeze=False)
    axes = axes[:, 0]
    a_pos, a_head = axes[0], axes[1] if head else None
    a_nees = axes[1 + bool(head)] if nees else None
    a_nis = axes[-1] if nis else None
    nis_band = []
    clipped = False
    top = 0.0
    bounds = len(err) <= 8  # more dashed lines than that hide the errors
    worlds = _dead_reckoning_curves(a_pos, rows, dead, times)
    for lab, series in sorted(err.items(), key=lambda kv: _natural(kv[0])):
        n = min(len(s) for s in series)
        t = times[lab][0][:n]
        mean_err = np.mean([s[:n] for s in series], axis=0)
        top = max(top, float(np.nanmax(mean_err)) if mean_err.size else 0.0)
        line, = a_pos.plot(t, mean_err, lw=1, label=lab)
        sd = np.mean([s[:n] for s in std[lab]], axis=0) if lab in std else None
        if bounds and sd is not None:
            a_pos.plot(t, 2 * np.hypot(sd[:, 0], sd[:, 1]), "--", lw=0.6, color=line.get_color())
        if a_head is not None and lab in head:
            a_head.plot(t, np.degrees(np.mean([s[:n] for s in head[lab]], axis=0)), lw=1,
                        color=line.get_color())
            if bounds and sd is not None:
                a_head.plot(t, np.degrees(2 * sd[:, 2]), "--", lw=0.6, color=line.get_color())
        if a_nees is not None and lab in nees:
            m = np.mean([s[:n] for s in nees[lab]], axis=0)
            a_nees.plot(t[8:], np.clip(m[8:], 0.1, 1e6), lw=1, color=line.get_color())
            clipped = True
        if a_nis is not None and lab in nis:
            nis_band.append(_nis_curve(a_nis, t, nis[lab], nis_dof[lab], n,
                                       line.get_color()))
    if a_nees is not None:
        runs = max(len(v) for v in nees.values())
        lo, hi = chi2_band(3, runs)
        a_nees.axhline(lo, color="k", ls="--", lw=0.8)
        a_nees.axhline(hi, color="k", ls="--", lw=0.8, label=f"95% band ({runs} runs)")
        a_nees.set_ylabel("pose NEES (3 dof)\ndrawn clipped to [0.1, 1e6]" if clipped
                          else "pose NEES (3 dof)")
        a_nees.set_yscale("log")  # diverged filters reach 1e3..1e6; the band stays readable
        a_nees.legend(fontsize=7)
    if a_nis is not None:
        _nis_band(a_nis, nis_band)
    if worlds and top > 0:  # dead reckoning drifts far: keep the filters readable
        a_pos.set_ylim(0.0, 1.5 * top)
    a_pos.set_ylabel("position error [m]")
    if a_head is not None:
        a_head.set_ylabel("heading error [deg]")
    a_pos.set_title(f"{name}" + (f" ({group})" if group else "") + ": Monte Carlo mean"
                    + (", dashed: mean 2σ bound" if bounds else ""), fontsize=9)
    axes[-1].set_xlabel("time [s]")
    a_pos.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fname = f"{name}_time.png" if not group else \
        f"{name}_time_{group.replace('/', '_')}.png"
    fig.savefig(out / fname, dpi=100)
    plt.close(fig)
    return fname


def ellipse_polyline(means: np.ndarray, covs: np.ndarray, k: float) -> np.ndarray:
    """The k-sigma outlines of :func:`uhs_gym.rendering.ellipse_points` as one ``(M * (n +
    1), 2)`` polyline, ellipses separated by NaN rows (one ``plot`` call for all)."""
    from uhs_gym.rendering import ellipse_points

    pts = ellipse_points(means, covs, nsigma=k, n=32)
    pts = np.concatenate([pts, np.full((len(pts), 1, 2), np.nan)], axis=1)
    return pts.reshape(-1, 2)


def ellipse_gain(covs: np.ndarray, extent: float, cap: float = 10.0) -> float:
    """Enlargement (1, 2, 5 or 10 at most) that makes the median 2-sigma ellipse about
    0.5 % of the plot ``extent`` [m] — sub-metre ellipses vanish on a 100-m map otherwise;
    the cap keeps the few large ones from covering the map."""
    sd = np.sqrt(np.maximum(np.linalg.eigvalsh(covs[..., :2, :2])[..., -1], 0.0))
    med = float(np.median(sd)) if sd.size else 0.0
    if not (med > 0 and math.isfinite(med)):
        return 1.0
    need = 0.005 * extent / (2.0 * med)
    if need <= 1.0:
        return 1.0
    decade = 10.0 ** math.floor(math.log10(need))
    return min(cap, next(decade * m for m in (1.0, 2.0, 5.0, 10.0) if decade * m >= need))


def _map_labels(labels: list[str], rows) -> list[str]:
    """All labels when few; otherwise one per filter (its last, e.g. most particles)."""
    if len(labels) <= 6:
        return labels
    last = {}
    for lab in labels:  # the ablations (no spread factor) only where nothing else is
        f = next(str(r["filter"]) for r in rows if r["label"] == lab)
        if f not in last or not lab.endswith("/nospread"):
            last[f] = lab
    return list(last.values())[:6]


def _frame(path: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Plot limits around a reference path ``(T, >=2)`` (true path, GPS) plus about a sensor
    range: a diverged estimate or dead reckoning must not shrink the picture, nor
    landmarks the robot never reached widen it."""
    lo, hi = path[:, :2].min(axis=0), path[:, :2].max(axis=0)
    pad = 0.05 * (hi - lo).max() + 10.0
    return lo - pad, hi + pad


def _map_figure(out: Path, name: str, rows, plt) -> str | None:
    """Thesis-style map per configuration (first seed with a map trace): true and estimated
    path with 2-sigma pose ellipses along it, true landmarks, estimated landmarks with
    their 2-sigma ellipses."""
    labels = _map_labels(sorted(dict.fromkeys(r["label"] for r in rows), key=_natural), rows)
    panels = []
    for lab in labels:
        ok = sorted((r for r in rows if r["label"] == lab and r.get("status") == "ok"),
                    key=lambda r: r["seed"])
        for r in ok:  # the first seed whose trace has the map (older caches lack it)
            f = _trace_file(out, r)
            if not f.exists():
                continue
            with np.load(f) as d:
                if "pose_cov" in d.files and "final_landmark_means" in d.files:
                    panels.append((lab, r, {k: d[k] for k in (
                        "true_pose", "est_pose", "pose_cov", "final_landmark_means",
                        "final_landmark_covs", "final_true_landmarks")}))
                    break
    if not panels:
        return None
    lo, hi = _frame(panels[0][2]["true_pose"])
    aspect = float(np.clip((hi[1] - lo[1]) / (hi[0] - lo[0]), 0.25, 1.5))
    cols = min(3, len(panels))
    nrows = -(-len(panels) // cols)
    fig, axes = plt.subplots(nrows, cols, figsize=(4.2 * cols, (4.2 * aspect + 0.8) * nrows),
                             squeeze=False)
    for ax in axes.ravel()[len(panels):]:
        ax.set_visible(False)
    # one enlargement for the whole figure (the smallest any panel needs), stated once
    gain = min(ellipse_gain(d["final_landmark_covs"] if len(d["final_landmark_means"])
                            else d["pose_cov"], float(np.ptp(_frame(d["true_pose"]), axis=0).max()))
               for _, _, d in panels)
    k = 2.0 * gain
    for ax, (lab, row, d) in zip(axes.ravel(), panels, strict=False):
        true, est, lm = d["true_pose"], d["est_pose"], d["final_true_landmarks"]
        lo, hi = _frame(true)
        mm, every = d["final_landmark_means"], max(1, len(est) // 25)
        ax.plot(lm[:, 0], lm[:, 1], ".", color="0.6", ms=2, label="true landmarks")
        ax.plot(true[:, 0], true[:, 1], "k-", lw=0.8, label="true path")
        ax.plot(est[:, 0], est[:, 1], "-", color="tab:blue", lw=0.8, label="estimate")
        e = ellipse_polyline(est[::every, :2], d["pose_cov"][::every, :2, :2], k)
        ax.plot(e[:, 0], e[:, 1], color="tab:blue", lw=0.5)
        if len(mm):
            e = ellipse_polyline(mm, d["final_landmark_covs"], k)
            ax.plot(e[:, 0], e[:, 1], color="tab:red", lw=0.4)
            ax.plot(mm[:, 0], mm[:, 1], "+", color="tab:red", ms=3, label="map")
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_aspect("equal")
        ax.set_title(f"{lab} (seed {int(row['seed'])}, RMSE {row['position_rmse']:.2f} m)",
                     fontsize=8)
        ax.set_xlabel("x [m]", fontsize=7)
        ax.set_ylabel("y [m]", fontsize=7)
        ax.tick_params(labelsize=7)
    axes[0, 0].legend(fontsize=6, loc="best")
    fig.suptitle(f"{name}: true (black) and estimated (blue) path with 2σ pose ellipses, "
                 f"estimated landmarks (red) with 2σ ellipses"
                 + (f", ellipses enlarged ×{gain:g}" if gain > 1 else ""), fontsize=8)
    fig.tight_layout()
    fname = f"{name}_map.png"
    fig.savefig(out / fname, dpi=90)
    plt.close(fig)
    return fname


def _path_figure(out: Path, name: str, rows, paths, plt) -> str:
    """Recorded data: each configuration's path (first run) over the reference points,
    dead reckoning, and the first configuration's final map."""
    ref = next(iter(_traces(out, rows, "ref_xy").values()))[0]
    fig, ax = plt.subplots(figsize=(6.5, 6))
    ax.plot(ref[:, 0], ref[:, 1], ".", color="0.6", ms=2, label="reference (GPS)")
    dr = _traces(out, rows, "dr_xy")
    if dr:
        d = next(iter(dr.values()))[0]
        ax.plot(d[:, 0], d[:, 1], "--", color="0.3", lw=0.8, label="dead reckoning")
    labels = sorted(paths, key=_natural)
    for lab in labels:
        ax.plot(paths[lab][0][:, 0], paths[lab][0][:, 1], lw=0.9, label=lab)
    maps = _traces(out, rows, "map_xy").get(labels[0])
    if maps and len(maps[0]):
        ax.plot(maps[0][:, 0], maps[0][:, 1], "+", color="g", ms=3,
                label=f"map of {labels[0]} ({len(maps[0])})")
    lo, hi = _frame(ref)  # dead reckoning may leave by hundreds of metres
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(name)
    ax.legend(fontsize=6, ncol=2, loc="best")
    fig.tight_layout()
    fname = f"{name}_paths.png"
    fig.savefig(out / fname, dpi=100)
    plt.close(fig)
    return fname


#: the verdict of every claim of a small-scale run
SMOKE = "smoke test, no verdict"
INTERIM = "not run (interim: runs missing)"


def _interim_text(cov: dict) -> str:
    """What an interim experiment lacks: stored of planned runs, and per incomplete
    configuration its stored of planned seeds."""
    parts = [f"{lab} {c['stored']}/{c['planned']}"
             for lab, c in sorted(cov["incomplete"].items(), key=lambda kv: _natural(kv[0]))]
    return (f"{cov['stored']} of {cov['planned']} planned runs stored; configurations with "
            f"runs missing (stored/planned seeds): {', '.join(parts)}")

WORLD_KEYS = ("scenario", "side", "area", "field", "noise", "variant", "association")


def world_key(row) -> tuple:
    """What the runs of a configuration drive through (scenario and its swept settings):
    configurations in the same world share a smoother reference."""
    return tuple(str(row.get(k)) for k in WORLD_KEYS)


def smoother_reference(rows) -> dict[tuple, float]:
    """Mean position RMSE of the iSAM2 smoother's runs per world (the report's accuracy
    yardstick; filters' RMSE are shown as a ratio to it)."""
    acc: dict[tuple, list[float]] = defaultdict(list)
    for r in rows:
        if str(r.get("filter")) == "isam2" and r.get("status") == "ok":
            acc[world_key(r)].append(float(r["position_rmse"]))
    return {w: float(np.mean(v)) for w, v in acc.items()}


def smoother_ratio(rows, label: str) -> tuple[float, float]:
    """Mean and 95 % half-width over seeds of ``label``'s RMSE divided by the iSAM2
    smoother's in the same world and seed (the same noise draws); NaN without pairs."""
    smooth = {(world_key(r), r["seed"]): float(r["position_rmse"]) for r in rows
              if str(r.get("filter")) == "isam2" and r.get("status") == "ok"}
    ratios = [float(r["position_rmse"]) / smooth[(world_key(r), r["seed"])] for r in rows
              if r.get("label") == label and r.get("status") == "ok"
              and str(r.get("filter")) != "isam2"
              and smooth.get((world_key(r), r.get("seed")), 0) > 0]
    return monte_carlo_summary(np.array(ratios, dtype=float))


def _dataset_summary(sub: list[dict]) -> list[str]:
    """Dead reckoning per odometry model, mean landmarks mapped per configuration and the
    shared odometry calibration of a real-data experiment (empty for simulations)."""
    lines: list[str] = []
    dead = [r for r in sub if r.get("dead_reckoning_rmse") is not None]
    if not dead:
        return lines
    by_label: dict[str, list[float]] = {}
    for r in sorted(sub, key=lambda r: _natural(r["label"])):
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


def _claims_table(exp, sub: list[dict], in_band: dict[str, float],
                  incomplete: dict, current: str = ""
                  ) -> tuple[list[str], list[tuple[str, str, str]]]:
    """The claims' table lines and ``(experiment, claim, shown verdict)`` of ``exp`` on its
    rows ``sub``; a claim that reads an ``incomplete`` configuration is not judged unless
    its complete parts already decide it (:meth:`Claim.judge_early`). With
    ``current`` (this code's version), a verdict resting on earlier code's runs says so."""
    kind = "claim" if exp.section == "—" else "thesis claim"
    lines = ["", f"| {kind} | measured | verdict |", "|---|---|---|"]
    verdicts = []
    # the NEES band share is a property of the label's runs together
    rows = [dict(r, nees_in_band=in_band.get(r["label"])) for r in sub]
    for claim in exp.claims:
        waiting = sorted(claim.waits_for(incomplete), key=_natural)
        try:
            early = claim.judge_early(rows, incomplete) if waiting else None
            if waiting and early is None:
                more = f" and {len(waiting) - 4} more" if len(waiting) > 6 else ""
                measured = f"waits for {', '.join(waiting[:4] if more else waiting)}{more}"
                if so_far := claim.judged_parts(rows, incomplete):
                    measured += f"; its complete parts so far: {so_far}"
                verdict = INTERIM
            else:
                measured, verdict = early or claim.judge(rows)
        except Exception as exc:  # missing configurations in a partial run
            measured, verdict = f"not judged ({type(exc).__name__}: {exc})", "—"
        # an early verdict reads the complete configurations only
        read = [r for r in sub if r["label"] not in waiting]
        note = claim_code_note(claim, read, current) if current and verdict != INTERIM else ""
        shown = f"**{verdict}**" + (f" ({note})" if note else "")
        lines.append(f"| {claim.text} | {measured} | {shown} |")
        verdicts.append((exp.name, claim.text, shown))
    return lines, verdicts


def _band_shares(out: Path, sub: list[dict], earlier: dict
                 ) -> tuple[dict[str, float], list[dict], dict]:
    """The NEES-band share per label (from the traces, else from the digest's ``earlier``
    entry of the same runs), the runs without traces, and the new digest entry."""
    in_band = _nees_in_band(out, sub)
    absent = _without_traces(out, sub)
    for lab in dict.fromkeys(r["label"] for r in absent):
        share = recorded_share(earlier, lab, sub)
        if share is not None:
            in_band[lab] = share
    record = {"nees_in_band": {lab: share_record(v, lab, sub)
                               for lab, v in sorted(in_band.items())},
              "source": earlier.get("source", "") if absent else
              "computed from the runs' traces by the report"}
    return in_band, absent, record


def _table_figures(name: str) -> tuple[str, ...]:
    """The figures that :func:`_figures` draws from the table alone (always redrawn)."""
    return (f"{name}_rmse.png", f"{name}_particles.png", f"{name}_vs_area.png",
            f"{name}_vs_side.png")


def _absent_text(absent: list[dict], sub: list[dict], in_band: dict[str, float],
                 kept: list[str]) -> str:
    """What the report of an experiment shows for runs whose traces are not here."""
    labels = sorted(dict.fromkeys(r["label"] for r in absent), key=_natural)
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
               "configurations from `digest.json` (computed from the same runs when their "
               f"traces were present), {len(with_nees) - len(recorded)} shown as —. "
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


def write_report(out: str | Path) -> Path:
    """Figures and ``REPORT.md`` for every experiment found in ``out/results.csv``."""
    out = Path(out)
    rows = read_table(out)
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        plt = None
    import numpy
    import scipy

    lines = ["# uhs-gym: reproducing the thesis' Chapter 5", "",
             f"Machine: {platform.platform()}, {os.cpu_count()} CPUs; Python "
             f"{platform.python_version()}, numpy {numpy.__version__}, scipy {scipy.__version__}.",
             "Each number is a Monte Carlo mean ± the half-width of its 95 % confidence "
             "interval over the runs (seeds) of that configuration. *NEES in band*: the share "
             "of steps at which the pose NEES averaged over the runs lies inside its 95 % "
             "chi-square band (3 dof; about 95 % for a consistent filter). *mean NEES* is ∞ "
             "when some step's NEES was infinite (a singular pose covariance), with the share "
             "of such steps and the mean over the finite ones beside it. *NIS/dof*: the "
             "normalised innovation squared per degree of freedom over the run (1 for a "
             "consistent filter). *run time*: the runs' summed wall time, one core each.", "",
             "**Verdict rule** (every thesis claim): a comparison \"A beats B\" is the paired "
             "per-seed difference (the same seed drives the same world noise) with its 95 % "
             "t interval — *holds* when it excludes zero in the claimed direction, *does not "
             "hold* when it excludes zero the other way, else *inconclusive* with the seeds "
             "that the observed spread says an effect of the measured size would need. \"A "
             "matches B\" is an equivalence test (two one-sided tests, 90 % interval) within "
             "the margin stated in the claim; \"about X\" (a figure the thesis quotes) is "
             "the same one-sample test within ±25 % of X. \"Consistent\" means the N-run "
             "average pose NEES lies inside its two-sided 95 % N-run chi-square band on at "
             "least 90 % of the steps (both bounds checked). A claim made of several "
             "comparisons holds when every one holds and does not hold when any does not; "
             "an interim report decides it as *does not hold* once a comparison whose "
             "configurations are complete does not hold, and names those it did not wait "
             "for. A configuration with failed "
             "runs or non-finite values is *not run*; no verdict comes from a point "
             "estimate, and a smoke test (`--scale small`) gives none.", "",
             "**Small-sample spread factor**: HybridSLAM and UHS scale the particle spread in "
             "a submap's pose covariance by n_e / (n_e − 4), n_e the effective number of "
             "independent particles (`spread_correction`, on by default in the hybrids). It "
             "was added after NEES results were seen, so every consistency claim reports the "
             "hybrids with and without it (labels ending `/nospread`).", ""]
    current = code_version()
    verdicts = []
    digest, new_digest = read_digest(out), {}
    coverage = read_coverage(out)
    order = {n: i for i, n in enumerate(EXPERIMENTS)}  # the thesis' order, not run order
    # experiments with stored runs, and those a --stored-only call planned but has none of
    names = dict.fromkeys([r["experiment"] for r in rows] + [
        n for n, c in coverage.items() if c.get("planned") and n in EXPERIMENTS])
    for name in sorted(names, key=lambda n: (order.get(n, len(order)), n)):
        exp = EXPERIMENTS.get(name)
        sub = [r for r in rows if r["experiment"] == name]
        head = f"## {name}" + (f" (thesis §{exp.section}): {exp.description}" if exp else "")
        if exp and exp.section == "—":
            head = f"## {name} (real data, the project's own claims): {exp.description}"
        lines += [head, ""]
        if exp and exp.notes:
            lines += [exp.notes, ""]
        if not sub:
            table, judged = _claims_table(exp, sub, {}, coverage[name]["incomplete"])
            lines += [f"**Not run**: none of its {coverage[name]['planned']} planned runs is "
                      "stored."] + table + [""]
            verdicts += judged
            continue
        lines += [ "| configuration | runs | failed | position RMSE [m] | final error [m] "
                  "| mean NEES | NEES in band | NIS/dof | map RMSE [m] | ms/step | "
                  "RMSE / smoother | run time [s] |",
                  "|---|---|---|---|---|---|---|---|---|---|---|---|"]
        earlier = digest.get(name, {})
        in_band, absent, record = _band_shares(out, sub, earlier)
        for lab in sorted(dict.fromkeys(r["label"] for r in sub), key=_natural):
            rr = [r for r in sub if r["label"] == lab]
            ok = [r for r in rr if r.get("status") == "ok"]

            def col(k, rows_=ok):
                return _column(rows_, k)

            ratio = _fmt(*smoother_ratio(sub, lab), 2)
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
        lines += ["", f"{len(sub)} runs, {'/'.join(map(str, seeds))} seeds per configuration, "
                  f"{cpu_text} (one core per run). *RMSE / smoother*: the "
                  "per-seed ratio to the iSAM2 smoother in the same world and seed, mean ± "
                  "95 % half-width.", "", code_versions_text(sub, current)]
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
            figs = _figures(out, name, sub, plt, in_band, kept)
            record["trace_figures"] = [f for f in figs if f not in _table_figures(name)]
            lines += [""] + [f"![{f}]({f})" for f in figs]
        new_digest[name] = record
        smoke = any(r.get("scale") == "small" for r in sub)
        incomplete = coverage.get(name, {}).get("incomplete") or {}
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
            verdicts += [(name, claim.text, f"**{SMOKE}**") for claim in exp.claims]
        elif exp:
            table, judged = _claims_table(exp, sub, in_band, incomplete, current)
            lines += table
            verdicts += judged
        lines.append("")
    lines += ["## Summary of claims", ""] + [f"* {n}: {t} — {v}" for n, t, v in verdicts]
    write_digest(out, new_digest)
    path = out / "REPORT.md"
    path.write_text("\n".join(lines) + "\n")
    return path
