"""Matplotlib figures of one episode (paper Fig. 3) and of a sweep (paper Figs. 4 and 5).

Figures are built on `matplotlib.figure.Figure` (Agg canvas) without pyplot, so nothing here
touches global state; callers save them with `fig.savefig(path)`.
"""
from __future__ import annotations

from dataclasses import dataclass

import matplotlib

matplotlib.use("Agg")  # headless CI machines; Figure() below never opens a window either way
import numpy as np
from matplotlib import colormaps
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

STAGE_NAMES = ("approach", "explore", "re-navigate")
STAGE_COLORS = ("tab:blue", "black", "tab:green")


@dataclass(frozen=True)
class FigureConfig:
    dpi: int = 120                 # readable on screen and in the README without MB-sized PNGs
    unknown_grey: str = "0.75"     # neutral grey for never-observed cells (paper Fig. 3 leaves them blank)
    cost_unknown: int = 255        # C_nav code of unknown cells (eq. 12 gives 0..252; 255 = unknown)
    view_margin_m: float = 2.0     # layers.png is cropped to RoI + observed cells + path, plus this margin
    max_target_labels: int = 30    # beyond this many targets their numbers only clutter panel (a)
    cost_max_shown: int = 254      # C_nav 0..252 valid (eq. 12), 253/254 inscribed/lethal drawn darkest


def stage_boundaries(t: np.ndarray, stage: np.ndarray) -> list[tuple[float, int]]:
    """(time, new stage) at each change of the stage label, in order."""
    t, stage = np.asarray(t), np.asarray(stage)
    if t.size == 0:
        return []
    idx = np.flatnonzero(np.diff(stage) != 0) + 1
    return [(float(t[i]), int(stage[i])) for i in idx]


def map_extent(shape: tuple[int, int], resolution: float, origin: tuple[float, float]) -> tuple[float, float, float, float]:
    """imshow extent (cell edges) of a grid [row = y, col = x] whose cell [0, 0] corner is `origin`."""
    rows, cols = shape
    x0, y0 = origin
    return (x0, x0 + cols * resolution, y0, y0 + rows * resolution)


def roi_rectangle(roi_mask: np.ndarray, resolution: float, origin: tuple[float, float]):
    """(x0, y0, width, height) of the bounding box of the RoI cells, or None if the mask is empty."""
    rows = np.flatnonzero(roi_mask.any(axis=1))
    cols = np.flatnonzero(roi_mask.any(axis=0))
    if rows.size == 0:
        return None
    x0 = origin[0] + cols[0] * resolution
    y0 = origin[1] + rows[0] * resolution
    return (x0, y0, (cols[-1] - cols[0] + 1) * resolution, (rows[-1] - rows[0] + 1) * resolution)


def explore_t0(trace: dict, approach_time_s: float | None = None) -> float:
    """Sim time at which exploration began: the summary's approach_time_s, else the first stage-1 sample.

    Table I's time (and the summary's time_s) count from there, so coverage curves do too."""
    if approach_time_s is not None and np.isfinite(approach_time_s):
        return float(approach_time_s)
    t, stage = np.asarray(trace["t"], dtype=float), np.asarray(trace["stage"])
    first = np.flatnonzero(stage == 1)
    return float(t[first[0]]) if first.size else 0.0


def view_limits(known: np.ndarray, resolution: float, origin: tuple[float, float], xy=None,
                margin: float = 2.0) -> tuple[float, float, float, float] | None:
    """(xmin, xmax, ymin, ymax) around the True cells of `known` and the points xy, plus margin."""
    rect = roi_rectangle(known, resolution, origin)
    xs, ys = [], []
    if rect is not None:
        xs += [rect[0], rect[0] + rect[2]]
        ys += [rect[1], rect[1] + rect[3]]
    if xy is not None and len(xy):
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        xy = xy[np.isfinite(xy).all(axis=1)]
        if len(xy):
            xs += [xy[:, 0].min(), xy[:, 0].max()]
            ys += [xy[:, 1].min(), xy[:, 1].max()]
    if not xs:
        return None
    return (min(xs) - margin, max(xs) + margin, min(ys) - margin, max(ys) + margin)


def _draw_stage_lines(ax, t, stage) -> None:
    for tb, s in stage_boundaries(t, stage):
        name = STAGE_NAMES[s] if 0 <= s < len(STAGE_NAMES) else f"stage {s}"
        ax.axvline(tb, color="0.4", ls=":", lw=1)
        ax.text(tb, 1.0, f" {name}", transform=ax.get_xaxis_transform(), va="top", ha="left", fontsize=8,
                color="0.3")


def coverage_figure(trace: dict, paper_ref: tuple[float, float] | None = None, roi: str = "",
                    target_ref: tuple[float, float] | None = None, t0: float = 0.0,
                    cfg: FigureConfig = FigureConfig()) -> Figure:
    """Coverage [%] vs time since exploration began (t0; the approach is at t < 0) with stage boundaries;
    paper_ref = (time_s, coverage_pct) of Table I; target_ref = (max time_s, min coverage_pct) of the issue."""
    fig = Figure(figsize=(7, 4), dpi=cfg.dpi)
    ax = fig.add_subplot()
    t, cov, stage = (np.asarray(trace[k], dtype=float) for k in ("t", "coverage_pct", "stage"))
    t = t - t0
    ax.plot(t, cov, color="tab:blue", lw=1.8, label="this run")
    _draw_stage_lines(ax, t, stage.astype(int))
    if paper_ref is not None:
        ax.plot(*paper_ref, marker="*", ms=14, color="tab:red", ls="none",
                label=f"paper Table I ({paper_ref[1]:.2f} % at {paper_ref[0]:.0f} s)")
    if target_ref is not None:
        ax.plot(*target_ref, marker="v", ms=9, color="tab:orange", ls="none",
                label=f"issue target (>= {target_ref[1]:.0f} % by {target_ref[0]:.0f} s)")
    ax.set_xlabel("time since exploration began [s] (approach at t < 0)")
    ax.set_ylabel("RoI coverage [%]")
    ax.set_ylim(0, 102)
    ax.set_title(f"Coverage during exploration{f' (RoI-{roi})' if roi else ''}")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    return fig


def _masked(layer: np.ndarray, unknown: np.ndarray) -> np.ma.MaskedArray:
    return np.ma.masked_array(layer, mask=unknown | ~np.isfinite(layer))


def _cmap(name: str, cfg: FigureConfig):
    return colormaps[name].with_extremes(bad=cfg.unknown_grey)


def _outline_patches(ax, regolith, label: bool = True) -> None:
    from matplotlib.patches import Circle

    for k, (x, y, r, *_rest) in enumerate(regolith):
        ax.add_patch(Circle((x, y), r, fill=False, ec="tab:orange", lw=1.0, ls=":",
                            label="regolith patches" if label and k == 0 else None))


def layers_figure(layers: dict, roi_mask: np.ndarray, resolution: float, origin: tuple[float, float],
                  hillshade: np.ndarray, trace: dict | None = None, targets: np.ndarray | None = None,
                  title: str = "", cfg: FigureConfig = FigureConfig(), regolith_patches=()) -> Figure:
    """Paper Fig. 3: (a) hillshade + trajectory + targets, (b) elevation, (c) T_g, (d) T_p, (e) T_c, (f) C_nav.

    `regolith_patches`: (x, y, radius, ...) of loose-regolith patches, outlined in (a), (d) and (e).

    Unknown cells (observed == 0, NaN, or C_nav == 255) are drawn in a neutral grey.
    """
    extent = map_extent(roi_mask.shape, resolution, origin)
    unobserved = np.asarray(layers["observed"]) < 0.5
    rect = roi_rectangle(roi_mask, resolution, origin)
    fig = Figure(figsize=(15, 9.5), dpi=cfg.dpi)
    axes = fig.subplots(2, 3)
    kw = dict(origin="lower", extent=extent, interpolation="nearest")

    ax = axes[0, 0]
    ax.imshow(hillshade, cmap="gray", vmin=0.0, vmax=1.0, **kw)
    if trace is not None and len(trace["t"]):
        stage = np.asarray(trace["stage"]).astype(int)
        for s in np.unique(stage):
            sel = np.where(stage == s, 1.0, np.nan)  # NaN breaks the line between stages
            name = STAGE_NAMES[s] if 0 <= s < len(STAGE_NAMES) else f"stage {s}"
            color = STAGE_COLORS[s] if 0 <= s < len(STAGE_COLORS) else "tab:purple"
            ax.plot(np.asarray(trace["x"]) * sel, np.asarray(trace["y"]) * sel, color=color,
                    ls="--" if s != 2 else "-", lw=1.2, label=name)
    if targets is not None and len(targets):
        tg = np.asarray(targets, dtype=float)
        ax.plot(tg[:, 0], tg[:, 1], ls="none", marker="o", mfc="none", mec="tab:red", ms=8, mew=1.5,
                label="targets")
        for k, (x, y) in enumerate(tg if len(tg) <= cfg.max_target_labels else [], start=1):
            ax.annotate(str(k), (x, y), xytext=(4, 4), textcoords="offset points", color="tab:red", fontsize=7)
    _outline_patches(ax, regolith_patches)
    ax.set_title("(a) terrain (hillshade), path and targets")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper right", fontsize=7)

    panels = [
        (axes[0, 1], "elevation", "(b) elevation", "terrain", None, None, "m", unobserved),
        (axes[0, 2], "traversability_geometric", "(c) geometric traversability $T_g$", "RdYlGn", 0, 1, "", unobserved),
        (axes[1, 0], "traversability_proprio", "(d) proprioceptive traversability $T_p$", "RdYlGn", 0, 1, "",
         np.zeros_like(unobserved)),  # proprio layers are sparse: only NaN marks unknown
        (axes[1, 1], "traversability_combined", "(e) combined traversability $T_c$", "RdYlGn", 0, 1, "", unobserved),
    ]
    for ax_, key, name, cmap, vmin, vmax, unit, unknown in panels:
        im = ax_.imshow(_masked(np.asarray(layers[key], dtype=float), unknown), cmap=_cmap(cmap, cfg),
                        vmin=vmin, vmax=vmax, **kw)
        fig.colorbar(im, ax=ax_, shrink=0.85, label=unit)
        ax_.set_title(name)
        if key in ("traversability_proprio", "traversability_combined"):
            _outline_patches(ax_, regolith_patches, label=False)

    ax = axes[1, 2]
    cost = np.asarray(layers["cost_nav"], dtype=float)
    im = ax.imshow(_masked(cost, cost >= cfg.cost_unknown), cmap=_cmap("inferno_r", cfg), vmin=0,
                   vmax=cfg.cost_max_shown, **kw)
    fig.colorbar(im, ax=ax, shrink=0.85, label="$C_{nav}$ (0..252; 253/254 inscribed/lethal)")
    ax.set_title("(f) navigation cost $C_{nav}$ (grey = unknown)")

    path_xy = np.column_stack([trace["x"], trace["y"]]) if trace is not None and len(trace["t"]) else None
    lim = view_limits(roi_mask | ~unobserved, resolution, origin, path_xy, cfg.view_margin_m)
    for ax_ in axes.ravel():
        if lim is not None:
            ax_.set_xlim(lim[0], lim[1])
            ax_.set_ylim(lim[2], lim[3])
        if rect is not None:
            ax_.add_patch(Rectangle(rect[:2], rect[2], rect[3], fill=False, ec="tab:cyan", lw=1.5, ls="-"))
        ax_.set_xlabel("x [m]")
        ax_.set_ylabel("y [m]")
        ax_.set_aspect("equal")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


def cot_figure(trace: dict, cot_explore: float, cot_renav: float, title: str = "",
               cfg: FigureConfig = FigureConfig()) -> Figure:
    """Left: mean CoT of exploration vs re-navigation (paper Fig. 5 for one run); right: windowed CoT trace."""
    fig = Figure(figsize=(11, 4), dpi=cfg.dpi)
    ax_bar, ax_tr = fig.subplots(1, 2, gridspec_kw=dict(width_ratios=(1, 2.4)))
    vals = [cot_explore, cot_renav]
    ax_bar.bar(["exploration", "re-navigation"], [v if np.isfinite(v) else 0.0 for v in vals],
               color=[STAGE_COLORS[1], STAGE_COLORS[2]], alpha=0.8)
    for k, v in enumerate(vals):
        ax_bar.text(k, v if np.isfinite(v) else 0.0, f"{v:.3f}" if np.isfinite(v) else "n/a", ha="center",
                    va="bottom", fontsize=9)
    ax_bar.set_ylabel("mean CoT (eq. 6)")
    ax_bar.set_title("stage means")
    t, cot, stage = (np.asarray(trace[k], dtype=float) for k in ("t", "cot_window", "stage"))
    stage = stage.astype(int)
    for s in np.unique(stage):
        sel = np.where(stage == s, cot, np.nan)
        name = STAGE_NAMES[s] if 0 <= s < len(STAGE_NAMES) else f"stage {s}"
        color = STAGE_COLORS[s] if 0 <= s < len(STAGE_COLORS) else "tab:purple"
        ax_tr.plot(t, sel, color=color, lw=1.0, label=name)
    _draw_stage_lines(ax_tr, t, stage)
    ax_tr.set_xlabel("time [s]")
    ax_tr.set_ylabel("CoT over the last 10 s")
    ax_tr.set_title("windowed CoT")
    ax_tr.grid(alpha=0.3)
    if ax_tr.get_legend_handles_labels()[0]:
        ax_tr.legend(fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


def coverage_all_figure(curves: dict, paper: dict | None = None, title: str = "",
                        cfg: FigureConfig = FigureConfig()) -> Figure:
    """Paper Fig. 4: coverage vs time of every RoI, mean and +-1 std band over seeds.

    curves: roi -> (t_grid, mean, std, n); paper: roi -> (time_s, coverage_pct) markers.
    """
    fig = Figure(figsize=(7.5, 4.5), dpi=cfg.dpi)
    ax = fig.add_subplot()
    colors = ("tab:blue", "tab:orange", "tab:green", "tab:purple", "tab:brown")
    for k, (roi, (t, mean, std, n)) in enumerate(sorted(curves.items())):
        c = colors[k % len(colors)]
        ax.plot(t, mean, color=c, lw=1.8, label=f"RoI-{roi} (n = {n})")
        if n > 1:
            ax.fill_between(t, mean - std, np.minimum(mean + std, 100.0), color=c, alpha=0.2, lw=0)
        if paper and roi in paper:
            ax.plot(*paper[roi], marker="*", ms=13, color=c, mec="k", ls="none")
    if paper:
        ax.plot([], [], marker="*", ms=11, color="w", mec="k", ls="none", label="paper Table I")
    ax.set_xlabel("time since exploration began [s]")
    ax.set_ylabel("RoI coverage [%]")
    ax.set_ylim(0, 102)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
    ax.set_title(title or "Coverage during autonomous exploration (mean +- std over seeds)")
    fig.tight_layout()
    return fig


def cot_bars_figure(per_roi: dict, annotations: dict | None = None, title: str = "",
                    cfg: FigureConfig = FigureConfig()) -> Figure:
    """Paper Fig. 5: mean CoT exploration vs re-navigation per RoI, error bars = sample std over seeds.

    per_roi: roi -> (explore Description, renav Description) from eval.stats.describe;
    annotations: roi -> text drawn above the pair (e.g. the paired test's p-values).
    """
    fig = Figure(figsize=(7, 4.2), dpi=cfg.dpi)
    ax = fig.add_subplot()
    rois = sorted(per_roi)
    x = np.arange(len(rois))
    w = 0.38
    for off, idx, label, color in ((-w / 2, 0, "exploration", STAGE_COLORS[1]),
                                   (w / 2, 1, "re-navigation", STAGE_COLORS[2])):
        d = [per_roi[r][idx] for r in rois]
        means = np.array([v.mean for v in d], dtype=float)
        errs = np.array([v.std if np.isfinite(v.std) else 0.0 for v in d], dtype=float)
        ax.bar(x + off, np.nan_to_num(means), w, yerr=errs, capsize=4, color=color, alpha=0.8, label=label)
    for k, r in enumerate(rois):
        if annotations and r in annotations:
            top = max((d.mean + (d.std if np.isfinite(d.std) else 0.0)) for d in per_roi[r] if np.isfinite(d.mean)) \
                if any(np.isfinite(d.mean) for d in per_roi[r]) else 0.0
            ax.text(k, top * 1.03, annotations[r], ha="center", va="bottom", fontsize=7)
    ax.margins(y=0.15)
    ax.set_xticks(x, [f"RoI-{r}\n(n = {per_roi[r][0].n})" for r in rois])
    ax.set_ylabel("mean CoT (eq. 6)")
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2, frameon=False)
    ax.set_title(title or "Average CoT: exploration vs re-navigation (error bars: std over seeds)")
    fig.tight_layout()
    return fig


def variants_figure(agg: list, metrics=("coverage_pct", "cot_explore", "cot_renav"), labels=None,
                    cfg: FigureConfig = FigureConfig()) -> Figure:
    """Ablations side by side: per metric, bars of every variant per RoI (mean, error bar = std over seeds).

    A variant that did not run on a RoI has no bar there (a gap, not a zero).

    agg: rows {'variant', 'roi', 'n', 'stats': {metric: Description}} from eval.report.aggregate.
    """
    labels = labels or {}
    variants = list(dict.fromkeys(g["variant"] for g in agg))
    rois = sorted({g["roi"] for g in agg})
    fig = Figure(figsize=(4.2 * len(metrics), 4), dpi=cfg.dpi)
    axes = np.atleast_1d(fig.subplots(1, len(metrics)))
    w = 0.8 / max(1, len(variants))
    for ax, m in zip(axes, metrics):
        for k, v in enumerate(variants):
            d = {g["roi"]: g["stats"][m] for g in agg if g["variant"] == v}
            # only the RoIs this variant ran on: a zero-height bar would read as a measured 0
            idx = [i for i, r in enumerate(rois) if r in d and np.isfinite(d[r].mean)]
            means = np.array([d[rois[i]].mean for i in idx], dtype=float)
            errs = np.array([d[rois[i]].std if np.isfinite(d[rois[i]].std) else 0.0 for i in idx], dtype=float)
            ax.bar(np.asarray(idx, dtype=float) + (k - (len(variants) - 1) / 2) * w, means, w, yerr=errs,
                   capsize=3, label=v, alpha=0.85, color=f"C{k}")
        ax.set_xticks(np.arange(len(rois)), [f"RoI-{r}" for r in rois])
        ax.set_xlim(-0.5, len(rois) - 0.5)
        ax.set_title(labels.get(m, m))
        ax.grid(axis="y", alpha=0.3)
    handles, names = axes[0].get_legend_handles_labels()
    fig.suptitle("Variants (mean, error bars: std over seeds)")
    fig.tight_layout(rect=(0, 0, 1, 0.9))
    fig.legend(handles, names, loc="upper center", bbox_to_anchor=(0.5, 0.93), ncol=max(1, len(variants)), fontsize=8,
               frameon=False)
    return fig


def trail_figure(traces: dict, roi_bounds=None, title: str = "", cfg: FigureConfig = FigureConfig()) -> Figure:
    """One episode's exploration path (stage 1, grey) and the re-navigation paths (stage 2) of several variants over
    it, e.g. {"combined (T_c)": trace, "geometric (T_g)": trace} of the same seed; `roi_bounds` (x0, x1, y0, y1)."""
    from eval.report import TRAIL_RADIUS_M, renav_trail_share  # the number in each legend entry

    fig = Figure(figsize=(6.4, 6.0), dpi=cfg.dpi)
    ax = fig.add_subplot()
    first = next(iter(traces.values()))
    ex = np.asarray(first["stage"]) == 1
    ax.plot(first["x"][ex], first["y"][ex], color="0.55", lw=6, alpha=0.35, solid_capstyle="round",
            label="exploration path")
    colors = colormaps["tab10"].colors
    for k, (label, tr) in enumerate(traces.items()):
        color = ("tab:red", "tab:blue")[k] if k < 2 else colors[k % len(colors)]
        rn = np.asarray(tr["stage"]) == 2
        ax.plot(tr["x"][rn], tr["y"][rn], color=color, lw=1.2,
                label=f"re-navigation, {label}: {100 * renav_trail_share(tr):.0f} % of it within {TRAIL_RADIUS_M} m "
                      f"of the exploration path")
    if roi_bounds is not None:
        x0, x1, y0, y1 = roi_bounds
        ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, ls="--", color="k", lw=0.8))
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.1), frameon=False)
    ax.set_title(title or "Where re-navigation walks")
    fig.tight_layout()
    return fig
