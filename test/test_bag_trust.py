"""A bag is verified before its numbers are believed (`kiro summary`, `kiro report`, `kiro sweep`).

Damaged chunks, statistics that disagree with the chunks, kiro-looking bags with missing topics,
short arrays or bad metadata: one line naming what is wrong, exit 2. No NaN in any JSON we write.
A bag says whether its run finished (the `kiro_run_end` record) and `kiro summary` warns about gaps.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from kiro_hydraulic import topics as T
from kiro_hydraulic.bag import BagWriter, cdr, qos_yaml_from_text
from kiro_hydraulic.cli.main import main
from kiro_hydraulic.config import load_config
from kiro_hydraulic.sim.recording import END_NAME, METADATA_NAME, end_record, run_metadata

DT = 1e-3


def strict_json(text: str):
    """json.loads that refuses NaN/Infinity, as strict parsers (JavaScript, jq) do."""
    def refuse(name):
        raise ValueError(f"non-standard JSON constant {name}")
    return json.loads(text, parse_constant=refuse)


def kiro_bag(path: Path, n: int = 400, drop=(), tank_width: int = len(T.TANK_STATE_LABELS), meta_edit=None,
             skip_periods=(), wrench_x=None, end: dict | None = None, chunk_size: int = 4096,
             tamper_count: int = 0) -> Path:
    """A small kiro-looking bag: ``n`` periods of every signal topic (contact at 100 N, x along the wall).

    ``drop``: topics left out; ``tank_width``: values per tank_state message; ``meta_edit(meta)`` edits the
    ``kiro_run`` record; ``skip_periods``: period indices missing on every topic; ``wrench_x(k)``: F_x;
    ``end``: the ``kiro_run_end`` record (None: none); ``tamper_count``: added to the statistics' total.
    """
    cfg = load_config("step_wall", overrides={"scenario.loss_time_s": n * DT / 2, "scenario.duration_s": n * DT})
    meta = run_metadata(cfg, "tank")
    if meta_edit:
        meta_edit(meta)
    w = BagWriter(path, chunk_size=chunk_size)
    w.add_metadata(METADATA_NAME, meta)
    ch = {t.name: w.add_topic(t.name, t.schema, qos_yaml_from_text(t.qos)) for t in T.TOPICS}
    quat = (0.0, 0.7071, 0.0, 0.7071)
    for k in range(n):
        if k in skip_periods:
            continue
        ns = k * 1_000_000
        fx = 100.0 if wrench_x is None else wrench_x(k)
        x = (2.2, 0.0, 0.2 + 0.02 * k * DT)
        row = [10.0, 1.0, 1.0 if k < n * 0.6 else 0.0, 1.0, 1.0, 0.0, 1.0][:tank_width]
        msgs = {T.WRENCH: cdr.encode_wrench_stamped(ns, T.BASE_FRAME, (fx, 0.0, 0.0), (0.0, 0.0, 0.0)),
                T.EE_POSE: cdr.encode_pose_stamped(ns, T.BASE_FRAME, x, quat),
                T.EE_POSE_DESIRED: cdr.encode_pose_stamped(ns, T.BASE_FRAME, (2.3, 0.0, x[2]), quat),
                T.EE_POSE_COMMANDED: cdr.encode_pose_stamped(ns, T.BASE_FRAME, (2.25, 0.0, x[2]), quat),
                T.TANK_STATE: cdr.encode_float64_multi_array(row, T.TANK_STATE_LABELS[:tank_width]),
                T.WALL_POSITION: cdr.encode_float64(2.2)}
        for topic, data in msgs.items():
            if topic not in drop:
                w.write(ch[topic], ns, data)
    if end is not None:
        w.add_metadata(END_NAME, end)
    w._mcap._message_count += tamper_count  # a writer whose statistics disagree with its chunks
    w.close()
    return path


COMPLETE = end_record(True, "run finished", "engine", steps_done=400, steps_expected=400)


def summary(*args, capsys) -> tuple[int, dict | None, str]:
    code = main(["summary", *map(str, args)])
    out, err = capsys.readouterr()
    return code, (strict_json(out) if code == 0 else None), err


def one_line(err: str) -> str:
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    return lines[0]


def flip(path: Path, at: int, n: int = 64) -> None:
    data = bytearray(path.read_bytes())
    for i in range(at, at + n):
        data[i] ^= 0xA5
    path.write_bytes(bytes(data))


def chunk_offsets(path: Path) -> list[int]:
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        return sorted(c.chunk_start_offset for c in make_reader(f).get_summary().chunk_indexes)


def test_a_bag_with_64_flipped_bytes_in_a_chunk_is_refused_naming_the_chunk_and_recover(tmp_path, capsys):
    bag = kiro_bag(tmp_path / "run.mcap", end=COMPLETE)
    assert summary(bag, capsys=capsys)[0] == 0
    offsets = chunk_offsets(bag)
    flip(bag, offsets[3] + 200)  # inside the compressed records of the 4th chunk
    code, _, err = summary(bag, capsys=capsys)
    line = one_line(err)
    assert code == 2
    assert f"chunk 4 of {len(offsets)}" in line and f"byte {offsets[3]}" in line
    assert "kiro bag recover" in line


def test_report_refuses_a_damaged_bag_and_writes_nothing(tmp_path, capsys):
    bag = kiro_bag(tmp_path / "run.mcap", end=COMPLETE)
    flip(bag, chunk_offsets(bag)[2] + 100)
    out = tmp_path / "report"
    code = main(["report", str(bag), "--out", str(out)])
    line = one_line(capsys.readouterr().err)
    assert code == 2 and "chunk 3 of" in line and "kiro bag recover" in line
    assert not out.exists()


def test_statistics_that_disagree_with_the_chunks_are_refused(tmp_path, capsys):
    bag = kiro_bag(tmp_path / "run.mcap", end=COMPLETE, tamper_count=7)
    code, _, err = summary(bag, capsys=capsys)
    line = one_line(err)
    assert code == 2 and "the statistics say" in line and "kiro bag recover" in line


def test_a_damaged_summary_section_is_refused(tmp_path, capsys):
    bag = kiro_bag(tmp_path / "run.mcap", end=COMPLETE)
    size = bag.stat().st_size
    flip(bag, size - 200, n=8)  # inside the summary section (chunk indexes / statistics)
    code, _, err = summary(bag, capsys=capsys)
    line = one_line(err)
    assert code == 2 and "kiro bag recover" in line


def test_a_damaged_metadata_record_outside_the_chunks_is_refused(tmp_path, capsys):
    """The run's metadata (scenario, config, contact-loss time) is in no chunk: the data section's CRC (DataEnd)
    covers it. One digit changed stays valid UTF-8 and parses, so only that CRC can tell."""
    bag = kiro_bag(tmp_path / "run.mcap", end=COMPLETE)
    data = bytearray(bag.read_bytes())
    at = data.index(b"force_desired_n")
    digit = next(i for i in range(at, at + 80) if data[i:i + 1] == b"1")  # in "[100.0, 0.0, 0.0]"
    data[digit] = ord("9")
    bag.write_bytes(bytes(data))
    code, _, err = summary(bag, capsys=capsys)
    line = one_line(err)
    assert code == 2 and "data section" in line and "fails its CRC" in line and "kiro bag recover" in line


def test_sweep_refuses_to_resume_over_a_damaged_point_bag(tmp_path, capsys):
    args = ["sweep", "--scenario", "step_wall", "--kpf", "1.75", "--kif", "2", "--duration", "0.05", "--jobs", "1",
            "--no-figures", "--quiet", "--out", str(tmp_path)]
    assert main(args) == 0
    capsys.readouterr()
    (bag,) = tmp_path.glob("*.mcap")
    flip(bag, chunk_offsets(bag)[0] + 100)
    code = main(args)
    line = one_line(capsys.readouterr().err.split("\n", 1)[1])  # after the "N points" progress line
    assert code == 2 and bag.name in line and "kiro bag recover" in line


@pytest.mark.parametrize(("kwargs", "named"), [
    ({"drop": (T.WRENCH,)}, "no messages on topic 'wrench'"),
    ({"drop": (T.TANK_STATE,)}, "no messages on topic 'tank_state'"),
    ({"tank_width": 3}, "tank_state message 0 has 3 values, expected 7"),
    ({"meta_edit": lambda m: m.pop("contact_loss_time_s")}, "no key 'contact_loss_time_s'"),
    ({"meta_edit": lambda m: m.update(contact_loss_time_s="soon")}, "'contact_loss_time_s' = 'soon'"),
    ({"meta_edit": lambda m: m.update(force_desired_n="[100, ")}, "'force_desired_n'"),
    ({"meta_edit": lambda m: m.pop("scenario")}, "no key 'scenario'"),
])
def test_a_kiro_looking_bag_with_something_missing_gets_one_line_naming_it(tmp_path, capsys, kwargs, named):
    bag = kiro_bag(tmp_path / "run.mcap", end=COMPLETE, **kwargs)
    code, _, err = summary(bag, capsys=capsys)
    line = one_line(err)
    assert code == 2 and named in line, line
    out = tmp_path / "report"
    assert main(["report", str(bag), "--out", str(out)]) == 2
    assert named in one_line(capsys.readouterr().err)


def test_non_finite_numbers_become_null_with_the_reason_in_the_summary_json(tmp_path, capsys):
    bag = kiro_bag(tmp_path / "run.mcap", end=COMPLETE, wrench_x=lambda k: float("nan") if k == 50 else 100.0)
    out_json = tmp_path / "s.json"
    assert main(["summary", str(bag), "--summary-json", str(out_json)]) == 0
    printed = strict_json(capsys.readouterr().out)
    stored = strict_json(out_json.read_text())
    assert printed == stored
    assert stored["force_rmse_contact_N"] is None and stored["max_force_N"] is None
    assert "not finite" in stored["null_reasons"]["force_rmse_contact_N"]


@pytest.mark.slow  # kiro report draws its figures too
def test_non_finite_numbers_become_null_in_the_report_metrics(tmp_path):
    bag = kiro_bag(tmp_path / "run.mcap", end=COMPLETE, wrench_x=lambda k: float("nan") if k == 50 else 100.0)
    assert main(["report", str(bag), "--out", str(tmp_path / "rep")]) == 0
    metrics = strict_json((tmp_path / "rep" / "metrics.json").read_text())
    assert metrics[str(bag)]["force_rmse_contact_N"] is None


def test_summary_says_whether_the_run_finished(tmp_path, capsys):
    done = kiro_bag(tmp_path / "done.mcap", end=COMPLETE)
    code, s, err = summary(done, capsys=capsys)
    assert code == 0 and s["complete"] is True and "incomplete_reason" not in s and not err
    crashed = kiro_bag(tmp_path / "crashed.mcap", end=None)
    code, s, err = summary(crashed, capsys=capsys)
    assert code == 0 and s["complete"] is False and "not closed cleanly" in s["incomplete_reason"]
    assert "incomplete run" in err
    # a recorder bag must also reach the configured duration (here 12 s; the bag holds 0.4 s)
    recorder_end = end_record(True, "recorder closed cleanly", "recorder")
    cfg12 = load_config("step_wall")
    stopped = kiro_bag(tmp_path / "stopped.mcap", end=recorder_end,
                       meta_edit=lambda m: m.update(config_yaml=run_metadata(cfg12, "tank")["config_yaml"]))
    ok = kiro_bag(tmp_path / "ok.mcap", end=recorder_end)
    code, s, _ = summary(stopped, capsys=capsys)
    assert s["complete"] is False and "end at 0.399 s of the run's 12 s" in s["incomplete_reason"]
    assert summary(ok, capsys=capsys)[1]["complete"] is True


def test_a_sim_killed_mid_run_leaves_a_bag_marked_incomplete(tmp_path, capsys):
    bag = tmp_path / "killed.mcap"
    proc = subprocess.Popen([sys.executable, "-m", "kiro_hydraulic.cli.main", "sim", "--duration", "12", "--out",
                             str(bag), "--quiet"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=False)
    deadline = time.monotonic() + 300
    try:
        while not (bag.is_file() and bag.stat().st_size > 200_000):  # the writer has several chunks out
            assert proc.poll() is None and time.monotonic() < deadline, "kiro sim ended before it could be killed"
            time.sleep(0.1)
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
    from kiro_hydraulic.bag.check import OK, check

    while check(bag).status != OK:  # the writer process sees the pipe close and finishes the bag
        assert time.monotonic() < deadline, check(bag).lines()[0]
        time.sleep(0.2)
    code, s, _ = summary(bag, capsys=capsys)
    assert code == 0 and s["complete"] is False and "not closed cleanly" in s["incomplete_reason"]


def test_a_finished_sim_bag_is_complete(tmp_path, capsys):
    bag = tmp_path / "run.mcap"
    assert main(["sim", "--duration", "0.2", "--out", str(bag), "--quiet"]) == 0
    capsys.readouterr()
    code, s, _ = summary(bag, capsys=capsys)
    assert code == 0 and s["complete"] is True


def test_summary_warns_on_stderr_when_a_1khz_topic_has_gaps(tmp_path, capsys):
    bag = kiro_bag(tmp_path / "gappy.mcap", end=COMPLETE, skip_periods={100, 101, 102, 250})
    code, s, err = summary(bag, capsys=capsys)
    assert code == 0
    assert "1 kHz topic 'wrench' has 2 gap(s), 4 sample(s) missing" in err
    assert "gap" not in summary(kiro_bag(tmp_path / "clean.mcap", end=COMPLETE), capsys=capsys)[2]


def test_recorder_losses_compare_the_recorded_counts_with_the_expected_1khz_counts(tmp_path):
    from kiro_hydraulic.sim.bag_summary import recorder_losses

    counts = {"/wrench": 11990, "/ee_pose": 12001, "/diagnostics": 40, "/clock": 12001}
    bag = kiro_bag(tmp_path / "rec.mcap", end=end_record(True, "recorder closed cleanly", "recorder", counts=counts,
                                                         gaps={"/wrench": 11}))
    losses = recorder_losses(bag, 12001)
    assert losses["/wrench"] == {"recorded": 11990, "expected": 12001, "lost": 11, "publisher_gaps": 11}
    assert losses["/ee_pose"]["lost"] == 0
    assert "/diagnostics" not in losses and "/clock" not in losses


def test_verify_reads_a_good_bag_and_counts_every_message(tmp_path):
    from kiro_hydraulic.bag.verify import verify

    v = verify(kiro_bag(tmp_path / "run.mcap", n=300, end=COMPLETE))
    assert v.chunks > 3 and v.crc_checked == v.chunks
    assert v.messages == 300 * 6 and v.per_topic[T.WRENCH] == 300


def test_json_safety_covers_numpy_and_nested_values():
    from kiro_hydraulic import jsonsafe

    text = jsonsafe.dumps({"a": np.float64("inf"), "b": {"c": [1.0, float("nan")]}, "d": np.int64(3)})
    doc = strict_json(text)
    assert doc["a"] is None and doc["b"]["c"] == [1.0, None] and doc["d"] == 3
    assert doc["null_reasons"] == {"a": "not finite (inf)", "b.c[1]": "not finite (nan)"}
