"""The detector's generalisation matrix: cases × controllers × sensor noise, run on the in-process engine.

A matrix file (``config/matrix/detector.yaml``) lists cases, each a scenario and parameter overrides,
the controllers to run them with, the overrides that switch the realistic sensor noise on, and
``after_event_s``: each run ends that long after the wall event has finished
(``scenario.loss_time_s + scenario.wall_ramp_s``), which is all the acceptance check needs and
saves the rest of the scenario's 12 s.

A run is a *point*: ``{"case", "scenario", "controller", "noise", "overrides"}``. :func:`run_matrix`
runs the points in parallel (one engine per worker process) and returns one result per point, in
order: the run summary (:mod:`kiro_hydraulic.sim.summary`) plus the point, the effective wall
event (``wall_x_mm``, ``wall_x_after_mm``) and ``error`` (the exception text, or null) — a run that
raises is a result, not an abort. With ``out_dir`` each result is stored as ``<key>.json`` and a
re-run reuses the stored results of the same point under the same configuration.
"""

from __future__ import annotations

import hashlib
import json
import multiprocessing as mp
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import yaml

from kiro_hydraulic.config import BY_NAME, SCENARIOS, VARIANTS, ConfigError, load_config, package_config_dir
from kiro_hydraulic.config import _Loader as ParamsLoader  # YAML 1.1 + "1.5e9" as a float, as params files


@dataclass(frozen=True)
class Matrix:
    cases: tuple[dict, ...]  # {"name", "scenario", "params": {name: value}}
    controllers: tuple[str, ...]
    noise: dict  # overrides of the noise-on runs
    after_event_s: float


def default_matrix_path() -> Path:
    return package_config_dir() / "matrix" / "detector.yaml"


def load_matrix(path: str | Path | None = None) -> Matrix:
    """Read and check a matrix file (:class:`ConfigError` naming the problem)."""
    path = Path(path) if path else default_matrix_path()
    try:
        doc = yaml.load(path.read_text(), Loader=ParamsLoader)
    except FileNotFoundError:
        raise ConfigError(f"matrix file not found: {path}") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"matrix file {path} is not valid YAML: {exc}".replace("\n", " ")) from None
    if not isinstance(doc, dict) or not isinstance(doc.get("cases"), list) or not doc["cases"]:
        raise ConfigError(f"matrix file {path}: expected a mapping with a non-empty 'cases' list")
    cases = []
    for i, c in enumerate(doc["cases"]):
        if not isinstance(c, dict) or not isinstance(c.get("name"), str) or "scenario" not in c:
            raise ConfigError(f"matrix file {path}: case {i} needs 'name' and 'scenario'")
        params = c.get("params") or {}
        if not isinstance(params, dict):
            raise ConfigError(f"matrix file {path}: case '{c['name']}': 'params' must be a mapping")
        if c["scenario"] not in SCENARIOS:
            raise ConfigError(f"matrix file {path}: case '{c['name']}': unknown scenario '{c['scenario']}'")
        unknown = [n for n in params if n not in BY_NAME]
        if unknown:
            raise ConfigError(f"matrix file {path}: case '{c['name']}': unknown parameter '{unknown[0]}'")
        cases.append({"name": c["name"], "scenario": c["scenario"], "params": dict(params)})
    names = [c["name"] for c in cases]
    if len(set(names)) != len(names):
        raise ConfigError(f"matrix file {path}: case names must be unique")
    controllers = tuple(doc.get("controllers") or VARIANTS)
    bad = [c for c in controllers if c not in VARIANTS]
    if bad:
        raise ConfigError(f"matrix file {path}: controller '{bad[0]}': allowed one of {', '.join(VARIANTS)}")
    after = doc.get("after_event_s", 1.5)
    if not isinstance(after, int | float) or after <= 0:
        raise ConfigError(f"matrix file {path}: 'after_event_s' must be a number > 0")
    return Matrix(tuple(cases), controllers, dict(doc.get("noise") or {}), float(after))


def matrix_points(matrix: Matrix, noise: tuple[bool, ...] = (False, True), controllers=None,
                  cases=None, extra: dict | None = None) -> list[dict]:
    """Points case-major, then noise off/on, then controller; ``cases``: names to keep (None: all);
    ``extra``: overrides added to every point (after the case's). A point whose configuration the
    schema refuses is kept (its run reports the refusal)."""
    points = []
    keep = None if cases is None else set(cases)
    unknown = sorted(keep - {c["name"] for c in matrix.cases}) if keep else []
    if unknown:
        raise ConfigError(f"unknown matrix case '{unknown[0]}'")
    for case in matrix.cases:
        if keep is not None and case["name"] not in keep:
            continue
        for noisy in noise:
            for ctl in controllers or matrix.controllers:
                ov = {**case["params"], **(matrix.noise if noisy else {}), **(extra or {})}
                if "scenario.duration_s" not in ov:
                    try:
                        cfg = load_config(case["scenario"], overrides=ov)
                        end = cfg["scenario.loss_time_s"] + cfg["scenario.wall_ramp_s"] + matrix.after_event_s
                        ov["scenario.duration_s"] = round(float(end), 6)
                    except ConfigError:
                        pass
                points.append({"case": case["name"], "scenario": case["scenario"], "controller": ctl,
                               "noise": bool(noisy), "overrides": ov})
    return points


def point_key(point: dict) -> str:
    """A file stem: the case name, noise, controller, and a hash of the point."""
    digest = hashlib.sha1(json.dumps(point, sort_keys=True, default=str).encode()).hexdigest()[:8]
    stem = "".join(c if c.isalnum() else "_" for c in point["case"]).strip("_")
    return f"{stem}_{'noise' if point['noise'] else 'clean'}_{point['controller']}-{digest}"


def config_sha(point: dict) -> str:
    """Hash of the point's effective configuration ("refused" if the schema refuses it)."""
    try:
        tree = load_config(point["scenario"], overrides=point["overrides"]).as_params_tree()
    except ConfigError:
        return "refused"
    return hashlib.sha1(json.dumps(tree, sort_keys=True, default=str).encode()).hexdigest()[:16]


def run_point(point: dict) -> dict:
    """One point on the in-process engine; the summary plus the point and the wall event (never raises)."""
    from kiro_hydraulic.sim.engine import Engine
    from kiro_hydraulic.sim.recording import run_metadata
    from kiro_hydraulic.sim.summary import signals_from_trace, summarize

    t0 = time.perf_counter()
    try:
        cfg = load_config(point["scenario"], overrides=point["overrides"])
    except ConfigError as err:
        return {"point": point, "refused": str(err), "error": None, "point_wall_time_s": 0.0}
    result = {"point": point, "refused": None, "wall_x_mm": cfg["scenario.wall_x_mm"],
              "wall_x_after_mm": cfg["scenario.wall_x_after_mm"], "error": None}
    try:
        engine = Engine(cfg, point["controller"])
        tr, timing = engine.run()
        result.update(summarize(signals_from_trace(tr), run_metadata(cfg, point["controller"])))
        result.update({k: round(v, 4) for k, v in timing.items()})
    except Exception as err:  # a run that raises is a finding of the matrix, not the end of it
        result["error"] = f"{type(err).__name__}: {err}"
    result["point_wall_time_s"] = round(time.perf_counter() - t0, 3)
    return result


def _stored(out: Path, point: dict, sha: str) -> dict | None:
    path = out / f"{point_key(point)}.json"
    try:
        result = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return result if result.get("point") == point and result.get("config_sha") == sha else None


def _run_and_store(args) -> dict:
    point, out, sha = args
    result = run_point(point)
    result["config_sha"] = sha
    if out is not None:
        path = Path(out) / f"{point_key(point)}.json"
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_text(json.dumps(result, indent=2) + "\n")
        os.replace(tmp, path)
    return result


def run_matrix(points: list[dict], jobs: int = 2, out_dir: str | Path | None = None,
               progress: bool = True) -> list[dict]:
    """Results of every point in order; stored ones in ``out_dir`` are reused, new ones stored there."""
    from kiro_hydraulic.sim.sweep import POOL_START, _worker_init

    out = Path(out_dir) if out_dir else None
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
    shas = [config_sha(p) for p in points]
    results: list[dict | None] = [(_stored(out, p, s) if out is not None else None) for p, s in zip(points, shas,
                                                                                                   strict=True)]
    todo = [i for i, r in enumerate(results) if r is None]
    t0 = time.perf_counter()

    def note(i, r):
        if progress:
            n = len(points) - len(todo) + note.done
            print(f"  [{n}/{len(points)}] {r['point']['case']} / {'noise' if r['point']['noise'] else 'clean'} / "
                  f"{r['point']['controller']}: detection {r.get('detection_time_s')}, "
                  f"lost {r.get('contact_lost_time_s')}{' ERROR' if r['error'] else ''}  "
                  f"({time.perf_counter() - t0:.0f} s)", file=sys.stderr, flush=True)

    note.done = 0
    args = [(points[i], str(out) if out is not None else None, shas[i]) for i in todo]
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    if jobs <= 1 or len(args) <= 1:
        for i, a in zip(todo, args, strict=True):
            results[i] = _run_and_store(a)
            note.done += 1
            note(i, results[i])
    else:
        with ProcessPoolExecutor(max_workers=jobs, mp_context=mp.get_context(POOL_START),
                                 initializer=_worker_init) as pool:
            for i, r in zip(todo, pool.map(_run_and_store, args), strict=True):
                results[i] = r
                note.done += 1
                note(i, r)
    return results  # type: ignore[return-value]
