"""``kiro report`` (bags → figures, metrics.json, metrics.md) and a sweep's table and overlay figures.

Report files (per scenario; prefixed ``<scenario>_`` when the bags mix scenarios):

    fig06_x.png  fig07_y.png  fig08_z.png   tool position vs desired (and wall)   [mm]
    fig09_tank.png                          tank energy with T_u / T_l [J], β, φ
    fig10_force.png                         contact force vs desired              [N]
    metrics.json  metrics.md                the summaries (kiro_hydraulic.sim.summary)

Sweep files: ``sweep.csv``, ``sweep.md`` and the overlays of paper Figs 11-15 (``fig11_x_gains.png``
and ``fig12_energy_gains.png`` for the rippled wall, ``fig13_x_gains.png`` and
``fig14_energy_gains.png`` for friction, ``fig15_beta_gains.png`` for both).
"""

from __future__ import annotations

from pathlib import Path

from kiro_hydraulic import jsonsafe
from kiro_hydraulic.report import figures, tables
from kiro_hydraulic.report.data import Run, run_from_bag, run_from_point

CONTROLLER_LABEL = {"tank": "impedance contact-loss (energy tank)", "conventional": "conventional impedance"}
OVERLAY_FIGS = {"rippled_wall": (11, 12), "friction": (13, 14)}


def label_runs(runs: list[Run], paths: list[Path]) -> None:
    """The paper's names when each controller appears once, else controller + bag name."""
    controllers = [r.controller for r in runs]
    unique = len(set(controllers)) == len(controllers)
    for r, p in zip(runs, paths, strict=True):
        r.label = CONTROLLER_LABEL.get(r.controller, r.controller) if unique else f"{r.controller} ({p.stem})"


class BagReadError(ValueError):
    """A bag that is missing, not MCAP, truncated past reading, or not a kiro run."""


def load_runs(paths: list[Path]) -> list[Run]:
    """Every bag as a :class:`Run`; :class:`BagReadError` naming the first bag that cannot be read."""
    runs = []
    for p in paths:
        if not p.is_file():
            raise BagReadError(f"bag not found: {p}")
        try:
            runs.append(run_from_bag(p))
        except ValueError as err:
            raise BagReadError(str(err)) from None
        except Exception as err:  # mcap raises several types for a non-MCAP or truncated file
            raise BagReadError(f"{p}: not a readable MCAP bag ({type(err).__name__}: {err})") from None
    return runs


def build_report(bags: list[str | Path], out_dir: str | Path) -> dict:
    """Write the figures and tables for ``bags``; return ``{"figures", "metrics": {bag: summary}, "runs"}``."""
    out = Path(out_dir)
    paths = [Path(b) for b in bags]
    runs = load_runs(paths)  # before anything is written: a bad bag leaves no half report behind
    out.mkdir(parents=True, exist_ok=True)
    label_runs(runs, paths)
    groups: dict[str, list[int]] = {}
    for i, r in enumerate(runs):
        groups.setdefault(r.scenario, []).append(i)
    written = []
    for scenario, idx in groups.items():
        prefix = f"{scenario}_" if len(groups) > 1 else ""
        sub = [runs[i] for i in idx]
        title = scenario.replace("_", " ")
        for axis, fig_no in ((0, 6), (1, 7), (2, 8)):
            written.append(figures.position_figure(
                sub, axis, out / f"{prefix}fig{fig_no:02d}_{figures.AXES[axis]}.png",
                title=f"End-effector position along {figures.AXES[axis].upper()} ({title})"))
        written.append(figures.tank_figure(sub, out / f"{prefix}fig09_tank.png",
                                           title=f"Energy tank and switching parameters ({title})"))
        written.append(figures.force_figure(sub, out / f"{prefix}fig10_force.png"))
    metrics = {str(p): r.summary for p, r in zip(paths, runs, strict=True)}
    tables.write_atomic(out / "metrics.json", jsonsafe.dumps(metrics, indent=2) + "\n")
    lead = [("bag", "_bag"), ("scenario", "scenario"), ("controller", "controller"),
            ("K_pf", "_kpf"), ("K_if", "_kif")]
    rows = [{**r.summary, "_bag": p.name, "_kpf": r.gains[0], "_kif": r.gains[1]} for p, r in zip(paths, runs,
                                                                                                   strict=True)]
    header, body = tables.rows(rows, lead)
    tables.write_atomic(out / "metrics.md", "# Run summaries\n\n" + tables.markdown(header, body))
    return {"figures": [str(p) for p in written], "metrics": metrics, "runs": runs}


def sweep_lead(param_names: list[str]) -> list[tuple[str, object]]:
    return [("K_pf", "K_pf"), ("K_if", "K_if")] + [(n, n) for n in param_names]


def sweep_table(summaries: list[dict], param_names: list[str], out_dir: str | Path) -> tuple[Path, Path]:
    """``sweep.csv`` and ``sweep.md``: one row per point, grid order."""
    out = Path(out_dir)
    header, body = tables.rows(summaries, sweep_lead(param_names))
    header += ["wall_time_s", "bag"]
    for row, s in zip(body, summaries, strict=True):
        row += [s.get("wall_time_s"), s.get("bag")]
    csv_path = tables.write_atomic(out / "sweep.csv", tables.csv_text(header, body))
    s0 = summaries[0] if summaries else {}
    ctl = " + ".join(dict.fromkeys(str(s.get("controller", "?")) for s in summaries)) or "?"
    md = (f"# Sweep: {s0.get('scenario', '?')} / {ctl}\n\n"
          f"{len(summaries)} points; contact loss at {s0.get('contact_loss_time_s', '?')} s; "
          "detection = first sample with β = 0.\n\n" + tables.markdown(header, body))
    md_path = tables.write_atomic(out / "sweep.md", md)
    return csv_path, md_path


def sweep_figures(summaries: list[dict], out_dir: str | Path) -> list[Path]:
    """Overlays of x, tank energy and β over the grid points (paper Figs 11-15)."""
    out = Path(out_dir)
    runs = [run_from_point(out / (s["bag"][: -len(".mcap")] + ".npz"), s, "") for s in summaries]
    if not runs:
        return []
    scenario = runs[0].scenario
    fx, fe = OVERLAY_FIGS.get(scenario, (11, 12))
    name = scenario.replace("_", " ")
    return [
        figures.gain_overlay(runs, "x", out / f"fig{fx}_x_gains.png",
                             f"End-effector X under different force gains ({name})"),
        figures.gain_overlay(runs, "energy", out / f"fig{fe}_energy_gains.png",
                             f"Tank energy under different force gains ({name})"),
        figures.gain_overlay(runs, "beta", out / "fig15_beta_gains.png",
                             f"Switching parameter β under different force gains ({name})"),
    ]
