"""kiro bag check / kiro bag recover: exit codes, recoverable counts at known chunk boundaries, lossless rewrite."""

from __future__ import annotations

import subprocess
import sys

import pytest
from mcap.reader import make_reader

from kiro_hydraulic.bag import BagWriter, cdr, msgdefs, qos_yaml, read_metadata, topic_counts
from kiro_hydraulic.bag.check import OK, TRUNCATED, UNREADABLE, check, recover
from kiro_hydraulic.cli.main import main

QOS = qos_yaml(reliability="best_effort", depth=3)


def _bag(path, chunks=5, per_chunk=40):
    """A bag flushed every ``per_chunk`` messages; returns the file size after each chunk (chunk ends)."""
    ends = []
    with BagWriter(path, chunk_size=1 << 30) as w:
        w.add_metadata("kiro_run", {"scenario": "step_wall", "controller": "tank"})
        a = w.add_topic("wrench", msgdefs.WRENCH_STAMPED, QOS)
        b = w.add_topic("/clock", msgdefs.CLOCK)
        k = 0
        for _ in range(chunks):
            for _ in range(per_chunk // 2):
                ns = k * 1_000_000
                w.write(a, ns, cdr.encode_wrench_stamped(ns, "base_link", [k, 0, 0], [0, 0, 0]))
                w.write(b, ns, cdr.encode_clock(ns))
                k += 1
            w.flush()
            ends.append(w._file.tell())
    return ends


def test_complete_bag_is_ok(tmp_path, capsys):
    bag = tmp_path / "ok.mcap"
    _bag(bag)
    assert check(bag).status == OK
    assert main(["bag", "check", str(bag)]) == 0
    out = capsys.readouterr().out
    assert "OK: indexed, 200 messages on 2 channels" in out
    assert "wrench: 100" in out


@pytest.mark.parametrize("chunk", [0, 2, 4])
def test_truncated_bag_reports_messages_of_complete_chunks(tmp_path, capsys, chunk):
    bag, cut = tmp_path / "full.mcap", tmp_path / "cut.mcap"
    ends = _bag(bag)
    data = bag.read_bytes()
    # cut inside the next chunk (or inside the summary after the last chunk)
    cut.write_bytes(data[:ends[chunk] + 30])
    expected = 40 * (chunk + 1)
    report = check(cut)
    assert report.status == TRUNCATED
    assert report.scan.messages == expected
    assert main(["bag", "check", str(cut)]) == 1
    assert f"TRUNCATED: {expected} messages recoverable" in capsys.readouterr().out

    fixed = tmp_path / "fixed.mcap"
    assert main(["bag", "recover", str(cut), str(fixed)]) == 0
    assert check(fixed).status == OK
    assert topic_counts(fixed) == {"wrench": expected // 2, "/clock": expected // 2}
    assert read_metadata(fixed, "kiro_run") == {"scenario": "step_wall", "controller": "tank"}
    with open(fixed, "rb") as f, open(bag, "rb") as g:
        s_new, s_old = make_reader(f).get_summary(), make_reader(g).get_summary()
        assert {c.topic: dict(c.metadata) for c in s_new.channels.values()} == \
               {c.topic: dict(c.metadata) for c in s_old.channels.values()}
        assert {s.name: s.data for s in s_new.schemas.values()} == {s.name: s.data for s in s_old.schemas.values()}
        assert s_new.chunk_indexes and s_new.statistics.message_count == expected
        new = [(m.channel_id, m.log_time, m.publish_time, m.sequence, m.data)
               for _, _, m in make_reader(f).iter_messages(log_time_order=False)]
        old = [(m.channel_id, m.log_time, m.publish_time, m.sequence, m.data)
               for _, _, m in make_reader(g).iter_messages(log_time_order=False)]
    assert new == old[:expected]


def test_cut_inside_first_chunk_is_truncated_with_nothing_recoverable(tmp_path):
    bag = tmp_path / "b.mcap"
    ends = _bag(bag)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(bag.read_bytes()[:ends[0] // 2])
    report = check(cut)
    assert report.status == TRUNCATED and report.scan.messages == 0


def test_unreadable_inputs(tmp_path, capsys):
    text = tmp_path / "x.mcap"
    text.write_text("not a bag\n")
    assert check(text).status == UNREADABLE
    assert main(["bag", "check", str(text)]) == 2
    assert main(["bag", "check", str(tmp_path / "missing.mcap")]) == 2
    assert main(["bag", "recover", str(text), str(tmp_path / "o.mcap")]) == 2
    err = capsys.readouterr()
    assert "not an MCAP file" in err.out and "not an MCAP file" in err.err
    assert not (tmp_path / "o.mcap").exists()
    bag = tmp_path / "b.mcap"
    _bag(bag)
    with pytest.raises(Exception, match="must differ"):
        recover(bag, bag)


def test_cli_errors_are_one_line_without_traceback(tmp_path, capsys):
    text = tmp_path / "x.mcap"
    text.write_text("junk")
    for args in (["bag", "check", str(text)], ["bag", "recover", str(tmp_path / "none"), str(tmp_path / "o")],
                 ["replay", str(text)], ["replay", str(tmp_path / "none.mcap")]):
        code = main(args)
        out, err = capsys.readouterr()
        assert code == 2, (args, err)
        assert len((err or out).strip().splitlines()) == 1, err
    # and as a process: the exit status, nothing but the line
    r = subprocess.run([sys.executable, "-m", "kiro_hydraulic.cli.main", "bag", "check", str(text)],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "Traceback" not in r.stderr + r.stdout, r.stderr
    assert len((r.stderr or r.stdout).strip().splitlines()) == 1, r.stderr
