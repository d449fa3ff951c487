"""MCAP recording: .part then rename, reading back (ours and the mcap reader), recovery of
truncated / SIGKILLed files, one-line errors, and the `rig recover` CLI."""

from __future__ import annotations

import io
import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from conftest import REPO_ROOT
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from rig.errors import RecordingError
from rig.mcap_lean import LeanWriter
from rig.messages import ActuatorMotors, ProcessStats, SimState, decoder_for, encode
from rig.record import PART_SUFFIX, McapRecorder, load_recording, recover

META = {"profile": {"yaml": "name: t\nseed: 3\n", "name": "t"},
        "rig": {"version": "0.1.0", "git_commit": "abc"},
        "host": {"cpu_model": "test cpu", "cores": 2}}


def _state(i: int) -> SimState:
    return SimState(stamp_ns=i * 4_000_000, seq=i, sent_ns=1_000 + i,
                    position=[float(i), 0.0, -2.0], velocity=[0.0, 0.0, 0.0],
                    acceleration=[0.0, 0.0, 0.0], q=[1.0, 0.0, 0.0, 0.0],
                    angular_velocity=[0.0, 0.0, 0.0], motor_thrust=[1.0, 1.0, 1.0, 1.0])


def _messages(n: int) -> list[tuple[str, bytes, int]]:
    """(topic, payload, log_time) with unique increasing log times over several topics."""
    out = []
    for i in range(n):
        k = i % 4
        if k == 0:
            topic, raw = "sim/state", encode(_state(i))
        elif k == 1:
            topic, raw = "fc/actuators", encode(ActuatorMotors(stamp_ns=i, seq=i // 4,
                                                                control=[0.1, 0.2, 0.3, 0.4]))
        elif k == 2:
            topic, raw = "monitor/fc", encode(ProcessStats(
                seq=i // 4, node="fc", pid=1, cpu_percent=12.5, ram_percent=1.0, rss_bytes=10,
                threads=3, ctx_voluntary=1, ctx_involuntary=2))
        else:
            topic, raw = "custom/unknown", b'{"anything": %d}' % i  # a topic the rig does not type
        out.append((topic, raw, 1_000_000_000 + i * 1_000_000))
    return out


def _write(path: Path, msgs, **kw) -> McapRecorder:
    rec = McapRecorder(path, metadata=META, **kw)
    for topic, raw, t in msgs:
        rec.write(topic, raw, log_time_ns=t, publish_time_ns=t - 10)
    return rec


def _read_all(path: Path):
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        msgs = [(ch.topic, m.log_time, bytes(m.data), sch) for sch, ch, m in
                reader.iter_messages(log_time_order=True)]
        meta = {md.name: dict(md.metadata) for md in reader.iter_metadata()}
    return summary, msgs, meta


# -- writing ------------------------------------------------------------------------------------
def test_part_then_rename(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    part = tmp_path / ("run.mcap" + PART_SUFFIX)
    msgs = _messages(40)
    rec = _write(path, msgs)
    assert part.is_file() and not path.exists()
    assert rec.count == 40 and not rec.finished
    rec.finish()
    assert path.is_file() and not part.exists()
    rec.finish()  # idempotent
    assert path.is_file()


def test_context_manager_finishes(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    with McapRecorder(path, metadata=META) as rec:
        rec.write("sim/state", encode(_state(0)), log_time_ns=5, publish_time_ns=4)
        rec.attach("model.npz", b"\x00model-bytes")
    assert path.is_file() and not (tmp_path / "run.mcap.part").exists()
    r = load_recording(path)
    assert r.attachments == {"model.npz": b"\x00model-bytes"}


def test_read_back_ours_and_mcap_reader(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    msgs = _messages(200)
    _write(path, msgs, chunk_size=4096).finish()

    # our reader
    r = load_recording(path)
    assert r.metadata["profile"]["yaml"] == META["profile"]["yaml"]
    assert r.metadata["host"] == {"cpu_model": "test cpu", "cores": "2"}  # MCAP metadata is text
    assert r.profile == {"name": "t", "seed": 3}
    assert set(r.topics) == {"sim/state", "fc/actuators", "monitor/fc"}  # unknown topic skipped
    assert r.undecodable == {}
    for topic, typ in (("sim/state", SimState), ("fc/actuators", ActuatorMotors),
                       ("monitor/fc", ProcessStats)):
        want = [(raw, t) for tp, raw, t in msgs if tp == topic]
        assert len(r.get(topic)) == len(want) == 50
        assert [decoder_for(typ).decode(raw) for raw, _ in want] == r.get(topic)
        assert list(r.log_times[topic]) == [t for _, t in want]
    assert r.get("sim/state")[7].position == [28.0, 0.0, -2.0]
    assert r.get("nope") == []
    # directory form
    assert len(load_recording(tmp_path).get("sim/state")) == 50

    # the mcap reader directly
    summary, got, meta = _read_all(path)
    assert summary is not None and summary.statistics.message_count == 200
    assert summary.statistics.chunk_count > 1
    assert [(tp, t, raw) for tp, t, raw, _ in got] == [(tp, t, raw) for tp, raw, t in msgs]
    for ch in summary.channels.values():
        assert ch.message_encoding == "json"
        if ch.topic == "custom/unknown":
            assert ch.schema_id == 0
        else:
            sch = summary.schemas[ch.schema_id]
            assert sch.encoding == "jsonschema"
            schema = json.loads(sch.data)
            assert schema["type"] == "object" and "stamp_ns" in schema["properties"]
    assert {s.name for s in summary.schemas.values()} == {
        "hitl_rig.SimState", "hitl_rig.ActuatorMotors", "hitl_rig.ProcessStats"}
    assert meta["profile"]["name"] == "t" and meta["rig"]["git_commit"] == "abc"
    # sequence numbers per channel and publish times as given
    with open(path, "rb") as f:
        seqs: dict[str, list[int]] = {}
        for _, ch, m in make_reader(f).iter_messages(log_time_order=True):
            seqs.setdefault(ch.topic, []).append(m.sequence)
            assert m.publish_time == m.log_time - 10
    assert all(v == list(range(len(v))) for v in seqs.values())


def test_kept_recording_is_what_load_recording_reads(tmp_path: Path) -> None:
    """keep=True: `recording()` decodes what was written, as reading the file back would
    (lockstep's summary input): topics, log times, metadata, attachments, bad payloads."""
    path = tmp_path / "run.mcap"
    msgs = _messages(200) + [("fc/actuators", b"{not json", 2_000_000_000),
                             ("_quarantine/fc/setpoint", b"{}", 2_000_000_001)]
    with _write(path, msgs, keep=True) as rec:
        rec.attach("model.npz", b"\x00model")
    kept, read = rec.recording(), load_recording(path)
    assert kept.topics == read.topics and set(kept.topics) == {"sim/state", "fc/actuators", "monitor/fc"}
    assert kept.log_times.keys() == read.log_times.keys()
    assert all((kept.log_times[t] == read.log_times[t]).all() for t in kept.log_times)
    assert kept.metadata == read.metadata and kept.attachments == read.attachments
    assert kept.undecodable == read.undecodable == {"fc/actuators": 1}
    assert kept.quarantined == read.quarantined == {"_quarantine/fc/setpoint": 1}
    with pytest.raises(ValueError, match="keep=True"):
        McapRecorder(tmp_path / "other.mcap").recording()


def test_lean_writer_writes_the_mcap_writers_bytes() -> None:
    """rig/mcap_lean.py's message path gives the file the library's own Writer gives, byte for
    byte (small chunks: many chunk boundaries, message indexes, out-of-order log times)."""
    msgs = _messages(300) + [("sim/state", b"{}", 1_000_000_000)]  # a log time back in time
    files = []
    for cls in (Writer, LeanWriter):
        buf = io.BytesIO()
        w = cls(buf, chunk_size=3000, compression=CompressionType.ZSTD)
        w.start(profile="", library="t")
        cids = {t: w.register_channel(topic=t, message_encoding="json", schema_id=0)
                for t in sorted({t for t, _, _ in msgs})}
        for i, (topic, raw, t) in enumerate(msgs):
            w.add_message(cids[topic], log_time=t, data=raw, publish_time=t - 10, sequence=i)
        w.add_attachment(create_time=1, log_time=2, name="a", media_type="b", data=b"c")
        w.finish()
        files.append(buf.getvalue())
    assert LeanWriter(io.BytesIO()).lean  # this mcap version has what the lean path keeps
    assert files[0] == files[1]


def test_zstd_chunks(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    _write(path, _messages(100), chunk_size=2048).finish()
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary.chunk_indexes
    assert {c.compression for c in summary.chunk_indexes} == {"zstd"}


# -- recovery ------------------------------------------------------------------------------------
@pytest.fixture
def finished(tmp_path: Path):
    """A finished recording with many small chunks, and its chunk layout."""
    path = tmp_path / "src" / "run.mcap"
    path.parent.mkdir()
    msgs = _messages(300)
    _write(path, msgs, chunk_size=3000).finish()
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    chunks = sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset)
    assert len(chunks) >= 5
    return path, msgs, chunks


def _offsets(path: Path, chunks) -> dict[str, int]:
    size = path.stat().st_size
    c0, c2, cl = chunks[0], chunks[2], chunks[-1]
    return {
        "after_magic": 8,
        "before_first_chunk": c0.chunk_start_offset,
        "mid_first_chunk": c0.chunk_start_offset + c0.chunk_length // 2,
        "end_of_third_chunk": c2.chunk_start_offset + c2.chunk_length,
        "one_byte_into_fourth_chunk": chunks[3].chunk_start_offset + 1,
        "mid_third_chunk": c2.chunk_start_offset + c2.chunk_length // 2,
        "mid_last_chunk": cl.chunk_start_offset + cl.chunk_length // 2,
        "end_of_last_chunk": cl.chunk_start_offset + cl.chunk_length,
        "mid_summary": (cl.chunk_start_offset + cl.chunk_length + size) // 2,
        "minus_one_byte": size - 1,
    }


OFFSET_NAMES = ["after_magic", "before_first_chunk", "mid_first_chunk", "end_of_third_chunk",
                "one_byte_into_fourth_chunk", "mid_third_chunk", "mid_last_chunk",
                "end_of_last_chunk", "mid_summary", "minus_one_byte"]


@pytest.mark.parametrize("where", OFFSET_NAMES)
def test_recover_truncated_part(finished, tmp_path: Path, where: str) -> None:
    path, msgs, chunks = finished
    cut = _offsets(path, chunks)[where]
    part = tmp_path / "cut" / ("run.mcap" + PART_SUFFIX)
    part.parent.mkdir()
    with open(path, "rb") as f:
        part.write_bytes(f.read(cut))
    # messages of every chunk that is complete before the cut survive; the rest are lost
    complete = [c for c in chunks if c.chunk_start_offset + c.chunk_length <= cut]
    last_t = max((c.message_end_time for c in complete), default=-1)
    expected = [(tp, t, raw) for tp, raw, t in msgs if t <= last_t]

    res = recover(part)
    assert res.out_path == part.parent / "run.mcap"
    assert res.out_path.is_file()
    assert res.messages == len(expected)
    assert not (part.parent / "run.mcap.tmp").exists()
    if where.startswith("mid") or where.startswith("one_byte"):
        assert res.truncated

    summary, got, meta = _read_all(res.out_path)
    assert summary is not None
    assert summary.statistics.message_count == len(expected)
    assert [(tp, t, raw) for tp, t, raw, _ in got] == expected
    if cut >= chunks[0].chunk_start_offset:  # metadata is written before the first chunk
        assert meta == {k: {kk: str(vv) for kk, vv in v.items()} for k, v in META.items()}
    for tp, _, _, sch in got:
        if tp != "custom/unknown":
            assert sch is not None and sch.encoding == "jsonschema"
    # our reader agrees
    r = load_recording(res.out_path)
    assert sum(len(v) for v in r.topics.values()) == sum(1 for e in expected if e[0] != "custom/unknown")


def test_recover_finished_file_keeps_everything(finished, tmp_path: Path) -> None:
    path, msgs, _ = finished
    out = tmp_path / "again.mcap"
    res = recover(path, out)
    assert res.out_path == out and res.messages == len(msgs) and not res.truncated
    _, got, _ = _read_all(out)
    assert [(tp, t, raw) for tp, t, raw, _ in got] == [(tp, t, raw) for tp, raw, t in msgs]


WRITER = textwrap.dedent("""
    import sys, time
    from pathlib import Path
    from rig.record import McapRecorder
    from rig.messages import Heartbeat, encode
    rec = McapRecorder(Path(sys.argv[1]), metadata={"rig": {"version": "x"}}, flush_s=0.0)
    n = int(sys.argv[2])
    for i in range(n):
        rec.write("sim/heartbeat", encode(Heartbeat(node="sim", counter=i, seq=i)),
                  log_time_ns=10 + i, publish_time_ns=10 + i)
    rec.maybe_flush()
    print("written", flush=True)
    time.sleep(120)
""")


def test_recover_after_sigkill_of_writer(tmp_path: Path, proc_reaper) -> None:
    """A recorder SIGKILLed after flushing loses nothing that was flushed."""
    path = tmp_path / "run.mcap"
    n = 150
    tree = proc_reaper.popen([sys.executable, "-c", WRITER, str(path), str(n)], cwd=REPO_ROOT,
                             stdout=subprocess.PIPE, text=True)
    line = tree.root.stdout.readline()
    assert line.strip() == "written", line
    os.kill(tree.root.pid, signal.SIGKILL)
    tree.root.wait(timeout=30)
    part = tmp_path / "run.mcap.part"
    assert part.is_file() and not path.exists()
    res = recover(part)
    assert res.messages == n
    r = load_recording(res.out_path)
    assert [h.counter for h in r.get("sim/heartbeat")] == list(range(n))
    assert r.metadata["rig"] == {"version": "x"}


# -- errors ------------------------------------------------------------------------------------
def _one_line(exc: BaseException) -> str:
    msg = str(exc)
    assert msg and "\n" not in msg, repr(msg)
    return msg


def test_load_errors_are_one_line(tmp_path: Path, finished) -> None:
    path, _, chunks = finished
    garbage = tmp_path / "garbage.mcap"
    garbage.write_bytes(os.urandom(5000))
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    cases = {garbage: "not an MCAP file", empty: "not an MCAP file",
             tmp_path / "missing.mcap": "no such recording"}
    for p, text in cases.items():
        with pytest.raises(RecordingError) as ei:
            load_recording(p)
        msg = _one_line(ei.value)
        assert text in msg and str(p) in msg


@pytest.mark.parametrize("frac", [0.3, 0.6, 0.95, 0.999])
def test_load_truncated_finished_file(finished, tmp_path: Path, frac: float) -> None:
    path, _, _ = finished
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * frac)])
    with pytest.raises(RecordingError) as ei:
        load_recording(cut)
    msg = _one_line(ei.value)
    assert str(cut) in msg


def test_load_magic_only(tmp_path: Path) -> None:
    p = tmp_path / "magic.mcap"
    p.write_bytes(b"\x89MCAP0\r\n" + b"\x00" * 3)
    with pytest.raises(RecordingError) as ei:
        load_recording(p)
    _one_line(ei.value)


def test_missing_recording_hints_recover(tmp_path: Path) -> None:
    (tmp_path / "run.mcap.part").write_bytes(b"\x89MCAP0\r\n")
    with pytest.raises(RecordingError) as ei:
        load_recording(tmp_path)
    msg = _one_line(ei.value)
    assert "rig recover" in msg and "run.mcap.part" in msg


def test_recover_errors(tmp_path: Path) -> None:
    with pytest.raises(RecordingError) as ei:
        recover(tmp_path / "nope.part")
    assert "no such file" in _one_line(ei.value)
    g = tmp_path / "g.part"
    g.write_bytes(b"not an mcap at all")
    with pytest.raises(RecordingError) as ei:
        recover(g)
    assert "not an MCAP file" in _one_line(ei.value)


# -- the CLI ----------------------------------------------------------------------------------
def _assert_cli_one_line_error(res, *needles: str) -> None:
    assert res.returncode == 2, (res.returncode, res.stderr)
    assert "Traceback" not in res.stderr + res.stdout, res.stderr
    lines = res.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), res.stderr
    for n in needles:
        assert n in lines[0], (n, lines[0])


def test_cli_recover(cli, finished, tmp_path: Path) -> None:
    path, msgs, chunks = finished
    part = tmp_path / "k" / "run.mcap.part"
    part.parent.mkdir()
    cut = chunks[3].chunk_start_offset + chunks[3].chunk_length // 2
    part.write_bytes(path.read_bytes()[:cut])
    res = cli(["recover", part])
    assert res.returncode == 0, res.stderr
    assert "Traceback" not in res.stderr
    out = part.parent / "run.mcap"
    assert str(out) in res.stdout and "truncated" in res.stdout
    expected = sum(1 for _, _, t in msgs if t <= chunks[2].message_end_time)
    assert f"recovered {expected} messages" in res.stdout
    summary, got, _ = _read_all(out)
    assert summary is not None and len(got) == expected
    # -o
    other = tmp_path / "other.mcap"
    res = cli(["recover", part, "-o", other])
    assert res.returncode == 0, res.stderr
    assert len(_read_all(other)[1]) == expected


def test_cli_recover_missing_and_garbage(cli, tmp_path: Path) -> None:
    missing = tmp_path / "missing.mcap.part"
    _assert_cli_one_line_error(cli(["recover", missing]), str(missing), "no such file")
    garbage = tmp_path / "garbage.mcap.part"
    garbage.write_bytes(os.urandom(3000))
    _assert_cli_one_line_error(cli(["recover", garbage]), str(garbage), "not an MCAP file")
    empty = tmp_path / "empty.mcap.part"
    empty.write_bytes(b"")
    _assert_cli_one_line_error(cli(["recover", empty]), str(empty), "not an MCAP file")
    assert not (tmp_path / "garbage.mcap").exists() and not (tmp_path / "empty.mcap").exists()


def test_cli_recover_into_missing_directory(cli, finished, tmp_path: Path) -> None:
    path, _, _ = finished
    part = tmp_path / "run.mcap.part"
    shutil.copy(path, part)
    dest = tmp_path / "no" / "such" / "dir" / "out.mcap"
    _assert_cli_one_line_error(cli(["recover", part, "-o", dest]), str(dest.parent))
