"""The paper's figures as PNGs (matplotlib, Agg backend: no display needed).

Every figure has two columns: the whole run (left) and a zoom on the contact loss (right,
``ZOOM_S`` around t_loss), both with the contact-loss instant as a grey vertical line and each
run's detection instant (first β = 0) as a marker. Axes: time [s]; position [mm]; force [N];
tank energy [J]. Line styles follow the paper: desired black solid, wall black dotted, conventional
impedance blue dash-dot, impedance with contact-loss handling (tank) red dashed.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from kiro_hydraulic.report.data import Run  # noqa: E402

ZOOM_S = (-0.4, 1.2)  # zoom window around the contact loss [s]
DPI = 110
AXES = "xyz"
STYLE = {"tank": {"color": "tab:red", "linestyle": "--"}, "conventional": {"color": "tab:blue", "linestyle": "-."}}
EXTRA_COLORS = ("tab:green", "tab:purple", "tab:orange", "tab:brown", "tab:pink", "tab:olive", "tab:cyan")


def run_styles(runs: list[Run]) -> list[dict]:
    """Paper styles for the first tank and conventional run; other colours for further runs."""
    styles, used, extra = [], set(), iter(EXTRA_COLORS * 10)
    for r in runs:
        if r.controller in STYLE and r.controller not in used:
            used.add(r.controller)
            styles.append(dict(STYLE[r.controller], linewidth=1.6))
        else:
            styles.append({"color": next(extra), "linestyle": "-", "linewidth": 1.2})
    return styles


def gain_styles(runs: list[Run]) -> list[dict]:
    """Figs 11-15: colour by K_pf, line style by K_if (the paper's nine line styles)."""
    kpf = sorted({r.gains[0] for r in runs})
    kif = sorted({r.gains[1] for r in runs})
    colors = ("tab:blue", "tab:green", "tab:red", "tab:purple", "tab:orange", "tab:brown", "tab:cyan")
    dashes = ("-", "--", ":", "-.", (0, (5, 1, 1, 1)), (0, (1, 3)))
    styles, seen = [], {}
    for r in runs:
        key = r.gains
        seen[key] = seen.get(key, -1) + 1  # several points with the same gains (swept params): vary width
        styles.append({"color": colors[kpf.index(r.gains[0]) % len(colors)],
                       "linestyle": dashes[kif.index(r.gains[1]) % len(dashes)],
                       "linewidth": 1.3 + 0.6 * seen[key]})
    return styles


def _frame(rows: int, title: str, height: float = 3.0):
    fig, axs = plt.subplots(rows, 2, figsize=(12, height * rows), squeeze=False,
                            gridspec_kw={"width_ratios": [1.6, 1.0]}, sharex="col")
    fig.suptitle(title, fontsize=12)
    return fig, axs


CHANGE_STYLE = {"linewidth": 1.0, "linestyle": (0, (1, 1.5)), "zorder": 1}


def _mark_loss(axs_row, runs: list[Run], styles: list[dict], series=None) -> None:
    t_loss = runs[0].loss_time_s
    for ax in axs_row:
        ax.axvline(t_loss, color="0.45", linewidth=1.0, linestyle=(0, (2, 2)), zorder=0)
        for r, st in zip(runs, styles, strict=True):  # live parameter changes (ros2 param set) of a graph run
            for t, what in r.param_changes:
                ax.axvline(t, color=st["color"], **CHANGE_STYLE)
                ax.annotate(what, xy=(t, 0.98), xycoords=("data", "axes fraction"), rotation=90, fontsize=6.5,
                            va="top", ha="right", color=st["color"], annotation_clip=True)
        if series is not None:
            for r, st in zip(runs, styles, strict=True):
                td = r.detection_time_s
                if td is not None:
                    ax.plot([td], [np.interp(td, r.t, series(r))], marker="o", markersize=5,
                            color=st["color"], markerfacecolor="white", zorder=5)
    t_end = max(float(r.t[-1]) for r in runs)
    axs_row[1].set_xlim(t_loss + ZOOM_S[0], min(t_loss + ZOOM_S[1], t_end))


def _zoom_ylim(ax, runs: list[Run], series_list) -> None:
    """Fit the zoom panel's y range to what is visible in it."""
    lo, hi = np.inf, -np.inf
    t0, t1 = ax.get_xlim()
    for r in runs:
        m = (r.t >= t0) & (r.t <= t1)
        for series in series_list:
            v = series(r)[m]
            v = v[np.isfinite(v)]
            if len(v):
                lo, hi = min(lo, v.min()), max(hi, v.max())
    if np.isfinite(lo) and np.isfinite(hi):
        pad = 0.08 * (hi - lo) if hi > lo else 1.0
        ax.set_ylim(lo - pad, hi + pad)


def _legend(fig, axs, runs: list[Run]) -> None:
    handles, labels = axs[0, 0].get_legend_handles_labels()
    handles.append(plt.Line2D([], [], color="0.45", linestyle=(0, (2, 2))))
    labels.append(f"contact loss ({runs[0].loss_time_s:g} s)")
    handles.append(plt.Line2D([], [], color="0.2", marker="o", markerfacecolor="white", linestyle=""))
    labels.append("detection (β → 0)")
    if any(r.param_changes for r in runs):
        handles.append(plt.Line2D([], [], color="0.2", **CHANGE_STYLE))
        labels.append("parameter change (ros2 param set)")
    fig.legend(handles, labels, loc="lower center", ncol=min(len(labels), 5), fontsize=9, frameon=False)


def _finish(fig, path: Path, bottom: float) -> Path:
    fig.tight_layout(rect=(0, bottom, 1, 0.96))
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def position_figure(runs: list[Run], axis: int, path: Path, styles: list[dict] | None = None,
                    title: str | None = None) -> Path:
    """Paper Figs 6-8 (and 11, 13): tool position along ``axis`` vs desired (and the wall for x)."""
    styles = styles or run_styles(runs)
    name = AXES[axis]
    fig, axs = _frame(1, title or f"End-effector position along {name.upper()}", height=4.2)
    ref = runs[0]
    for ax in axs[0]:
        ax.plot(ref.t, ref.x_desired[:, axis], color="black", linewidth=1.4, label=f"{name} desired")
        if axis == 0:
            ax.plot(ref.t, ref.wall_x, color="black", linestyle=":", linewidth=1.4, label="wall (environment)")
        for r, st in zip(runs, styles, strict=True):
            ax.plot(r.t, r.x[:, axis], label=r.label, **st)
        ax.set_xlabel("time t [s]")
        ax.grid(alpha=0.3)
    axs[0, 0].set_ylabel(f"{name} position [mm]")
    axs[0, 0].set_title("whole run", fontsize=10)
    axs[0, 1].set_title("around the contact loss", fontsize=10)
    _mark_loss(axs[0], runs, styles, lambda r: r.x[:, axis])
    series = [lambda r: r.x[:, axis]] + ([lambda r: r.wall_x] if axis == 0 and len(runs) == 1 else [])
    _zoom_ylim(axs[0, 1], runs, series + [lambda r: r.x_desired[:, axis]] * (axis != 0))
    _legend(fig, axs, runs)
    return _finish(fig, path, bottom=0.05 + 0.035 * (1 + len(runs) // 5))


def force_figure(runs: list[Run], path: Path, styles: list[dict] | None = None) -> Path:
    """Paper Fig. 10: contact force F_x vs the desired force."""
    styles = styles or run_styles(runs)
    fig, axs = _frame(1, "Contact force along X", height=4.2)
    ref = runs[0]
    for ax in axs[0]:
        ax.plot(ref.t, np.full_like(ref.t, ref.force_desired_n), color="black", linewidth=1.4,
                label="F desired")
        for r, st in zip(runs, styles, strict=True):
            ax.plot(r.t, r.force, label=f"F ext, {r.label}", **st)
        ax.set_xlabel("time t [s]")
        ax.grid(alpha=0.3)
    axs[0, 0].set_ylabel("contact force F_x [N]")
    axs[0, 0].set_title("whole run", fontsize=10)
    axs[0, 1].set_title("around the contact loss", fontsize=10)
    _mark_loss(axs[0], runs, styles, lambda r: r.force)
    _zoom_ylim(axs[0, 1], runs, [lambda r: r.force])
    _legend(fig, axs, runs)
    return _finish(fig, path, bottom=0.05 + 0.035 * (1 + len(runs) // 5))


def tank_figure(runs: list[Run], path: Path, styles: list[dict] | None = None,
                title: str = "Energy tank and switching parameters") -> Path:
    """Paper Fig. 9 (12, 14, 15): tank energy with T_u and T_l, β and φ."""
    styles = styles or run_styles(runs)
    fig, axs = _frame(3, title, height=2.6)
    rows = [("tank energy T [J]", lambda r: r.energy), ("β (force loop on = 1)", lambda r: r.beta),
            ("φ (set point faded = 0)", lambda r: r.phi)]
    for i, (ylabel, series) in enumerate(rows):
        for ax in axs[i]:
            for r, st in zip(runs, styles, strict=True):
                ax.plot(r.t, series(r), label=r.label, **st)
            ax.grid(alpha=0.3)
        axs[i, 0].set_ylabel(ylabel)
        _mark_loss(axs[i], runs, styles, series)
        if i > 0:
            for ax in axs[i]:
                ax.set_ylim(-0.15, 1.15)
                ax.set_yticks([0, 1])
    _energy_limits(axs[0], runs)
    _zoom_ylim(axs[0, 1], runs, [lambda r: r.energy, lambda r: np.full_like(r.t, r.T_u_j)])
    for ax in axs[-1]:
        ax.set_xlabel("time t [s]")
    axs[0, 0].set_title("whole run", fontsize=10)
    axs[0, 1].set_title("around the contact loss", fontsize=10)
    _legend(fig, axs, runs)
    return _finish(fig, path, bottom=0.04 + 0.025 * (1 + len(runs) // 5))


def _energy_limits(axs_row, runs: list[Run]) -> None:
    T_u, T_l = runs[0].T_u_j, runs[0].T_l_j
    for ax in axs_row:
        if np.isfinite(T_u):
            ax.axhline(T_u, color="black", linestyle=":", linewidth=1.2, label=f"T_u = {T_u:g} J")
        if np.isfinite(T_l):
            ax.axhline(T_l, color="0.5", linestyle=":", linewidth=1.0, label=f"T_l = {T_l:g} J")


def gain_overlay(runs: list[Run], quantity: str, path: Path, title: str) -> Path:
    """Paper Figs 11-15: one line per grid point, colour = K_pf, style = K_if."""
    styles = gain_styles(runs)
    for r in runs:
        r.label = f"K_pf {r.gains[0]:g}, K_if {r.gains[1]:g}" + _param_label(r.summary)
    if quantity == "x":
        return position_figure(runs, 0, path, styles, title)
    if quantity not in ("energy", "beta"):
        raise ValueError(f"unknown overlay quantity '{quantity}'")
    series = (lambda r: r.energy) if quantity == "energy" else (lambda r: r.beta)
    ylabel = "tank energy T [J]" if quantity == "energy" else "β (force loop on = 1)"
    fig, axs = _frame(1, title, height=4.2)
    for ax in axs[0]:
        for r, st in zip(runs, styles, strict=True):
            ax.plot(r.t, series(r), label=r.label, **st)
        ax.set_xlabel("time t [s]")
        ax.grid(alpha=0.3)
    axs[0, 0].set_ylabel(ylabel)
    _mark_loss(axs[0], runs, styles, series)
    if quantity == "energy":
        _energy_limits(axs[0], runs)
        _zoom_ylim(axs[0, 1], runs, [series, lambda r: np.full_like(r.t, r.T_u_j)])
    else:
        for ax in axs[0]:
            ax.set_ylim(-0.15, 1.15)
            ax.set_yticks([0, 1])
        dets = [r.detection_time_s for r in runs if r.detection_time_s is not None]
        if dets:  # the switching instants differ by ms: zoom on them (paper Fig. 15)
            t_loss = runs[0].loss_time_s
            axs[0, 1].set_xlim(t_loss - 0.02, max(dets) + 0.03)
    axs[0, 0].set_title("whole run", fontsize=10)
    axs[0, 1].set_title("around the contact loss", fontsize=10)
    _legend(fig, axs, runs)
    return _finish(fig, path, bottom=0.05 + 0.035 * (1 + len(runs) // 5))


def _param_label(summary: dict) -> str:
    point = summary.get("point") or {}
    return "".join(f", {name.split('.')[-1]} {v}" for name, v in (point.get("params") or {}).items())
