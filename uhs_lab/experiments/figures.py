"""The report's figures: RMSE per configuration, errors and NEES over time, the
loop-size curves, the particle sweep, maps with their 2-sigma ellipses, and recorded
paths (PNG files in the results folder)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from uhs_gym.metrics import chi2_band, monte_carlo_summary
from uhs_lab.experiments.traces import natural, trace_file, traces, world_key


def draw_figures(out: Path, name: str, rows, plt, in_band: dict[str, float],
             kept: list[str] | None = None) -> list[str]:
    """The experiment's figures (PNG names in ``out``). ``kept``: when some runs' traces
    are absent, the figures drawn from traces are not redrawn — these earlier ones are
    shown instead; the figures drawn from the table are redrawn either way."""
    figs = []
    labels = sorted(dict.fromkeys(r["label"] for r in rows), key=natural)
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
    elif any(trace_file(out, r).exists() for r in rows):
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
    paths = traces(out, rows, "est_xy")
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
    for lab in sorted(dead, key=natural):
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
    err = traces(out, rows, "position_error")
    if not err:
        return None
    head = traces(out, rows, "orientation_error")
    std = traces(out, rows, "pose_std")
    nees = traces(out, rows, "nees")
    times = traces(out, rows, "time")
    dead = traces(out, rows, "dead_reckoning_error")
    nis, nis_dof = traces(out, rows, "nis"), traces(out, rows, "nis_dof")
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
    for lab, series in sorted(err.items(), key=lambda kv: natural(kv[0])):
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
    labels = _map_labels(sorted(dict.fromkeys(r["label"] for r in rows), key=natural), rows)
    panels = []
    for lab in labels:
        ok = sorted((r for r in rows if r["label"] == lab and r.get("status") == "ok"),
                    key=lambda r: r["seed"])
        for r in ok:  # the first seed whose trace has the map (older caches lack it)
            f = trace_file(out, r)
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
    ref = next(iter(traces(out, rows, "ref_xy").values()))[0]
    fig, ax = plt.subplots(figsize=(6.5, 6))
    ax.plot(ref[:, 0], ref[:, 1], ".", color="0.6", ms=2, label="reference (GPS)")
    dr = traces(out, rows, "dr_xy")
    if dr:
        d = next(iter(dr.values()))[0]
        ax.plot(d[:, 0], d[:, 1], "--", color="0.3", lw=0.8, label="dead reckoning")
    labels = sorted(paths, key=natural)
    for lab in labels:
        ax.plot(paths[lab][0][:, 0], paths[lab][0][:, 1], lw=0.9, label=lab)
    maps = traces(out, rows, "map_xy").get(labels[0])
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


def table_figures(name: str) -> tuple[str, ...]:
    """The figures that :func:`draw_figures` draws from the table alone (always redrawn)."""
    return (f"{name}_rmse.png", f"{name}_particles.png", f"{name}_vs_area.png",
            f"{name}_vs_side.png")
