"""kiro sweep: case-2 nine-point table, resume after a kill, dask backend = local backend (8 s runs).

One nine-point sweep is started in a child process and killed (SIGKILL, parent only) once two points
are done; the re-run must keep those two untouched and compute the other seven. The dask backend then
re-runs two of the points on a LocalCluster (loopback, 2 workers) and must give the same rows.
"""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest

from kiro_hydraulic.cli.main import main
from kiro_hydraulic.cli.sweep import parse_params, split_values
from kiro_hydraulic.config import ConfigError
from kiro_hydraulic.sim.sweep import config_sha, finished, grid_points, point_key, run_sweep, strip_timing

ROOT = Path(__file__).resolve().parents[1]
LOSS = 7.62
KPF, KIF = [1.0, 1.75, 2.0], [1.0, 2.0, 3.0]
SHORT = {"scenario.duration_s": 8.0}
ARGS = ["sweep", "--scenario", "rippled_wall", "--kpf", "1,1.75,2", "--kif", "1,2,3", "--duration", "8",
        "--jobs", "2", "--quiet"]


def _done(out: Path) -> dict[str, int]:
    return {p.name: p.stat().st_mtime_ns for p in out.glob("*.json")}


@pytest.fixture(scope="module")
def killed(tmp_path_factory):
    """A sweep killed after two points: (out dir, {json: mtime} at the kill, pids left running)."""
    out = tmp_path_factory.mktemp("sweep")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))}
    proc = subprocess.Popen([sys.executable, "-m", "kiro_hydraulic.cli.main", *ARGS, "--out", str(out)],
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 150
    while len(_done(out)) < 2 and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    children = psutil.Process(proc.pid).children(recursive=True) if proc.poll() is None else []
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=10)
    _, alive = psutil.wait_procs(children, timeout=10)  # pool workers notice the dead parent and exit
    for p in alive:
        p.kill()
    return out, _done(out), alive


@pytest.fixture(scope="module")
def resumed(killed):
    """The same command re-run on the killed sweep's directory: (out, exit status, stderr)."""
    out = killed[0]
    before = set(_done(out))
    t0 = time.perf_counter()
    rc = main([*ARGS, "--out", str(out)])
    return out, rc, before, time.perf_counter() - t0


def _table(out: Path) -> list[dict]:
    with open(out / "sweep.csv", newline="") as f:
        return list(csv.DictReader(f))


@pytest.mark.slow
def test_killed_sweep_kept_its_finished_points_and_left_no_workers(killed):
    out, done, alive = killed
    assert 2 <= len(done) < 9, sorted(done)
    assert not alive, f"pool workers outlived the killed sweep: {alive}"
    for name in done:  # each finished point is complete: summary, bag, overlay signals
        stem = name[: -len(".json")]
        assert (out / f"{stem}.mcap").stat().st_size > 100_000 and (out / f"{stem}.npz").is_file()
        assert json.loads((out / name).read_text())["detection_time_s"] is not None


@pytest.mark.slow
def test_rerun_skips_finished_points_and_completes_the_nine_row_table(killed, resumed):
    out, rc, before, _ = resumed
    assert rc == 0
    after = _done(out)
    assert len(after) == 9
    # the points finished before the kill were not recomputed (file untouched)
    assert {n: after[n] for n in killed[1]} == killed[1]
    assert not list(out.glob("*.tmp"))
    rows = _table(out)
    assert [(float(r["K_pf"]), float(r["K_if"])) for r in rows] == [(p, i) for p in KPF for i in KIF]
    late = [(r["K_pf"], r["K_if"], r["detection_time_s"]) for r in rows
            if not r["detection_time_s"] or not 0.0 < float(r["detection_time_s"]) - LOSS <= 0.04]
    assert not late, late
    md = [line for line in (out / "sweep.md").read_text().splitlines() if line.startswith("| ")]
    assert len(md) == 10  # header + nine rows
    for fig in ("fig11_x_gains.png", "fig12_energy_gains.png", "fig15_beta_gains.png"):
        assert (out / fig).stat().st_size > 20_000, fig


@pytest.mark.slow
def test_a_third_run_computes_nothing(resumed, capsys):
    out = resumed[0]
    before = _done(out)
    assert main([*ARGS, "--out", str(out), "--no-figures"]) == 0
    assert _done(out) == before
    assert "0 points computed, 9 already done" in capsys.readouterr().err


@pytest.mark.slow
def test_dask_backend_gives_the_same_rows_as_the_local_one(resumed, tmp_path):
    import distributed  # a pinned requirement: its absence is a failure, not a skip

    local_out = resumed[0]
    points = grid_points("rippled_wall", [2.0], [1.0, 3.0], overrides=SHORT)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None) as cluster:
        res = run_sweep(points, tmp_path, backend="dask", address=cluster.scheduler_address, progress=False)
    assert len(res.computed) == 2 and not res.skipped
    for spec, got in zip(points, res.summaries, strict=True):
        want = finished(local_out, spec)
        assert want is not None, point_key(spec)
        assert strip_timing(got) == strip_timing(want)
        # the bag came back from the worker intact: same size as the local one (same run, same encoder)
        assert (tmp_path / got["bag"]).stat().st_size == (local_out / want["bag"]).stat().st_size
    assert finished(tmp_path, points[0]) is not None  # written as done: a re-run would skip it


def test_point_keys_and_resume_follow_the_whole_spec(tmp_path):
    a = grid_points("rippled_wall", [1.0], [2.0], overrides=SHORT)[0]
    b = grid_points("rippled_wall", [1.0], [2.0], overrides={"scenario.duration_s": 9.0})[0]
    assert point_key(a) != point_key(b) and point_key(a).startswith("kpf1_kif2-")
    from kiro_hydraulic.bag import BagWriter

    BagWriter(tmp_path / f"{point_key(a)}.mcap").close()  # a valid (empty) bag: finished() verifies it
    (tmp_path / f"{point_key(a)}.json").write_text(json.dumps({"point": {**a, "K_if": 3.0}}))
    assert finished(tmp_path, a) is None  # a JSON for another spec under this name is not "done"
    (tmp_path / f"{point_key(a)}.json").write_text(json.dumps({"point": a, "config_sha": config_sha(a),
                                                               "detection_time_s": 7.65}))
    assert finished(tmp_path, a)["detection_time_s"] == 7.65
    # done under another base configuration (e.g. config/kiro.yaml retuned since): not done
    assert finished(tmp_path, a, sha="0" * 16) is None
    (tmp_path / f"{point_key(a)}.mcap").write_bytes(b"x")
    with pytest.raises(ValueError, match="not an MCAP file"):  # a damaged bag is not believed done
        finished(tmp_path, a)
    (tmp_path / f"{point_key(a)}.mcap").unlink()
    assert finished(tmp_path, a) is None  # no bag: not done


def test_grid_order_and_parameter_values():
    pts = grid_points("friction", [1.0, 2.0], [3.0], params={"tank.T_u_j": [24.0, 32.0]})
    assert [(p["K_pf"], p["params"]["tank.T_u_j"]) for p in pts] == [(1.0, 24.0), (1.0, 32.0), (2.0, 24.0),
                                                                       (2.0, 32.0)]
    assert split_values("1, 2,[3,4],{a: 1, b: 2}") == ["1", "2", "[3,4]", "{a: 1, b: 2}"]
    assert parse_params(["tank.T_u_j=24,32", "inner.K1=[1,2,3,4,5,6]"]) == {
        "tank.T_u_j": [24, 32], "inner.K1": [[1, 2, 3, 4, 5, 6]]}
    with pytest.raises(ConfigError):
        parse_params(["tank.T_u_j"])


def test_bad_parameter_is_refused_before_any_point_runs(tmp_path, capsys):
    assert main(["sweep", "--kpf", "1", "--kif", "1", "--param", "tank.T_uu_j=1,2", "--out", str(tmp_path)]) == 2
    assert "unknown parameter 'tank.T_uu_j'" in capsys.readouterr().err
    assert main(["sweep", "--kpf", "1,x", "--out", str(tmp_path)]) == 2
    assert not list(tmp_path.iterdir())


@pytest.mark.graph
def test_lockstep_points_in_parallel_each_have_their_own_domain_and_no_cross_talk(tmp_path):
    """Two node-graph points at once (different K_pf): each bag is its own engine run, number for number.

    Were the two graphs on one ROS domain, each plant would also take the other's valve commands and
    each recorder would record both graphs: the counts would double and the trajectories would differ
    from the engine's.
    """

    from kiro_hydraulic.config import load_config
    from kiro_hydraulic.sim.engine import Engine
    from kiro_hydraulic.sim.recording import load_signals
    from kiro_hydraulic.sim.sweep import point_overrides
    from kiro_hydraulic.topics import EE_POSE, WRENCH

    points = grid_points("step_wall", [1.0, 2.0], [3.0], overrides={"scenario.duration_s": 0.6}, mode="lockstep")
    res = run_sweep(points, tmp_path, jobs=2, progress=False)
    assert len({s["ros_domain_id"] for s in res.summaries}) == 2, res.summaries
    forces = []
    for spec, s in zip(points, res.summaries, strict=True):
        sig, _ = load_signals(tmp_path / s["bag"])
        tr, _ = Engine(load_config("step_wall", overrides=point_overrides(spec)), "tank").run()
        assert len(sig["t_" + WRENCH]) == len(tr.t) == 601
        assert sig[EE_POSE] == pytest.approx(tr.x, abs=1e-9)
        assert sig[WRENCH] == pytest.approx(tr.wrench, abs=1e-6)
        forces.append(sig[WRENCH][:, 0])
    assert abs(forces[0] - forces[1]).max() > 1.0  # the two points really differ (in contact by 0.6 s)
