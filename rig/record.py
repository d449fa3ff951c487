"""MCAP recordings: writing (crash-safe), reading back, and recovering a killed recorder's file.

Writing::

    with McapRecorder(run_dir / "run.mcap", metadata={...}) as rec:
        rec.write("sim/state", payload_bytes, log_time_ns=recv_ns, publish_time_ns=sent_ns)
    # run.mcap.part while recording, renamed to run.mcap by finish()/__exit__
    rec.recording()   # with keep=True: what was written, decoded (= load_recording, unread)

Chunks are zstd-compressed and flushed at least every `flush_s` seconds, so a recorder killed
with SIGKILL loses at most the last second: `recover()` (`rig recover`) rebuilds a valid,
indexed file from the `.part`. Channels use message encoding `json` with a `jsonschema`
schema per message type, which Foxglove reads directly. Log time is the recorder's receive
wall clock; publish time is the sender's `sent_ns`; `stamp_ns` (sim time) is in the payload.

Reading::

    rec = load_recording("recordings/<run>/run.mcap")
    rec.topics["fc/odometry"]      # list of decoded VehicleOdometry, in log-time order
    rec.log_times["fc/odometry"]   # numpy int64 ns
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
import yaml
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Schema
from mcap.records import Message as McapMessage
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType

from rig import __version__
from rig.errors import RecordingError
from rig.mcap_lean import LeanWriter, gc_paused
from rig.messages import Message, decoder_for, json_schema
from rig.registry import type_for_topic

PART_SUFFIX = ".part"
PROFILE_ATTACHMENT = "profile.yaml"


class McapRecorder:
    """An MCAP writer that is always finished or recoverable (context manager)."""

    def __init__(
        self,
        path: str | Path,
        *,
        metadata: dict[str, dict[str, str]] | None = None,
        chunk_size: int = 1 << 20,
        flush_s: float = 1.0,
        keep: bool = False,
    ) -> None:
        """`keep`: also hold every written payload of the rig's own types for `recording()`."""
        self.path = Path(path)
        self.part_path = self.path.with_name(self.path.name + PART_SUFFIX)
        self._file: BinaryIO = open(self.part_path, "wb")  # noqa: SIM115 - the recording stays open until finish()
        self._writer = LeanWriter(self._file, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self._writer.start(profile="", library=f"hitl-rig/{__version__}")
        for name, values in (metadata or {}).items():
            self._writer.add_metadata(name, {k: str(v) for k, v in values.items()})
        self._flush_ns = int(flush_s * 1e9)
        self._last_flush = time.monotonic_ns()
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._open: dict[str, list[Any]] = {}  # topic -> [channel id, next sequence, kept lists]
        self.count = 0
        self.finished = False
        self._metadata = {name: {k: str(v) for k, v in values.items()} for name, values in (metadata or {}).items()}
        self._attachments: dict[str, bytes] = {}
        # topic -> ([payload], [log time]) of what was written, for recording(); None: not kept
        self._kept: dict[str, tuple[list[bytes], list[int]]] | None = {} if keep else None

    def __enter__(self) -> McapRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.finish()

    def _channel_for(self, topic: str) -> int:
        cid = self._channels.get(topic)
        if cid is not None:
            return cid
        msg_type = type_for_topic(topic)
        schema_id = 0
        if msg_type is not None:
            name = msg_type.__name__
            schema_id = self._schemas.get(name, 0)
            if not schema_id:
                schema_id = self._writer.register_schema(
                    name=f"hitl_rig.{name}", encoding="jsonschema",
                    data=json.dumps(json_schema(msg_type)).encode())
                self._schemas[name] = schema_id
        cid = self._writer.register_channel(topic=topic, message_encoding="json", schema_id=schema_id)
        self._channels[topic] = cid
        return cid

    def declare(self, topic: str, schema_name: str, schema: dict[str, Any]) -> None:
        """Give `topic` a JSON channel with this schema (for types that are not the rig's own,
        e.g. Foxglove's `foxglove.SceneUpdate`); call it before the topic's first `write`."""
        if topic in self._channels:
            return
        schema_id = self._schemas.get(schema_name, 0)
        if not schema_id:
            schema_id = self._writer.register_schema(name=schema_name, encoding="jsonschema",
                                                     data=json.dumps(schema).encode())
            self._schemas[schema_name] = schema_id
        self._channels[topic] = self._writer.register_channel(
            topic=topic, message_encoding="json", schema_id=schema_id)

    def write(self, topic: str, data: bytes, *, log_time_ns: int, publish_time_ns: int) -> None:
        ch = self._open.get(topic)
        if ch is None:  # the topic's first message: its channel, sequence and kept lists
            ch = self._open[topic] = [self._channel_for(topic), 0, None]
            if self._kept is not None:
                ch[2] = self._kept.setdefault(topic, ([], []))
        seq = ch[1]
        ch[1] = seq + 1
        self._writer.add_message(ch[0], log_time_ns, data, publish_time_ns, seq)
        self.count += 1
        kept = ch[2]
        if kept is not None:
            kept[0].append(data)
            kept[1].append(log_time_ns)
        self.maybe_flush()

    @gc_paused()
    def recording(self) -> Recording:
        """What was written (keep=True), decoded as `load_recording` decodes the file: the rig's
        own topics in write order (= log-time order per topic when each topic's log times
        rise, as in lockstep), metadata and attachments. Saves reading the file back."""
        if self._kept is None:
            raise ValueError("McapRecorder: recording() needs keep=True")
        rec = Recording(path=self.path, metadata={k: dict(v) for k, v in self._metadata.items()},
                        attachments=dict(self._attachments))
        _decode_into(rec, ((topic, d, t) for topic, (payloads, times) in self._kept.items()
                           for d, t in zip(payloads, times)))
        return rec

    def maybe_flush(self) -> None:
        """Close the open chunk if the last flush was `flush_s` ago (call it when idle too)."""
        now = time.monotonic_ns()
        if now - self._last_flush >= self._flush_ns:
            self._writer.flush()
            self._last_flush = now

    def attach(self, name: str, data: bytes, media_type: str = "application/octet-stream") -> None:
        now = time.time_ns()
        self._attachments[name] = bytes(data)
        self._writer.add_attachment(create_time=now, log_time=now, name=name,
                                    media_type=media_type, data=data)

    def attach_profile(self, yaml_text: str) -> None:
        """The resolved profile as an attachment (`profile.yaml`). Every run has one, which
        also keeps the summary valid: the mcap writer always writes a SummaryOffset for the
        attachment index, and an empty group draws "SummaryOffset points to missing group"."""
        self.attach(PROFILE_ATTACHMENT, yaml_text.encode(), "application/yaml")

    def finish(self) -> None:
        """Write the summary and index, close, and rename `.part` to the final name."""
        if self.finished:
            return
        self.finished = True
        self._writer.finish()
        self._file.flush()
        os.fsync(self._file.fileno())
        self._file.close()
        os.replace(self.part_path, self.path)


# -- reading ---------------------------------------------------------------------------
@dataclass
class Recording:
    """A recording decoded into typed messages per topic, in log-time order."""

    path: Path
    topics: dict[str, list[Any]] = field(default_factory=dict)
    log_times: dict[str, np.ndarray] = field(default_factory=dict)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    attachments: dict[str, bytes] = field(default_factory=dict)
    undecodable: dict[str, int] = field(default_factory=dict)
    quarantined: dict[str, int] = field(default_factory=dict)  # bad input set aside by the recorder

    def get(self, topic: str) -> list[Any]:
        return self.topics.get(topic, [])

    @property
    def profile(self) -> dict[str, Any]:
        text = self.metadata.get("profile", {}).get("yaml", "")
        return yaml.safe_load(text) if text else {}


def _open_checked(path: str | Path) -> Path:
    p = Path(path)
    if p.is_dir():
        p = p / "run.mcap"
    if not p.is_file():
        part = p.with_name(p.name + PART_SUFFIX)
        hint = f" (found {part.name}: run `rig recover {part}`)" if part.is_file() else ""
        raise RecordingError(f"{p}: no such recording{hint}")
    with open(p, "rb") as f:
        if f.read(8) != b"\x89MCAP0\r\n":
            raise RecordingError(f"{p}: not an MCAP file")
    return p


def read_profile(path: str | Path) -> dict[str, Any]:
    """The resolved profile a recording carries (its metadata), without reading the messages."""
    p = _open_checked(path)
    try:
        with open(p, "rb") as f:
            for md in make_reader(f).iter_metadata():
                if md.name == "profile":
                    return yaml.safe_load(md.metadata.get("yaml", "")) or {}
    except Exception as exc:  # noqa: BLE001 - a damaged file raises whatever the mcap reader meets
        raise RecordingError(f"{p}: damaged recording ({type(exc).__name__}: {exc})") from None
    return {}


def iter_raw(path: str | Path, topics: list[str] | None = None) -> Iterator[tuple[str, McapMessage]]:
    """(topic, raw MCAP message) in log-time order; a damaged file is a RecordingError."""
    p = _open_checked(path)
    try:
        with open(p, "rb") as f:
            reader = make_reader(f)
            for _schema, channel, message in reader.iter_messages(topics=topics, log_time_order=True):
                yield channel.topic, message
    except (McapError, EOFError, ValueError, KeyError, OSError) as exc:  # zstd errors are ValueError-like
        raise RecordingError(f"{p}: damaged recording ({type(exc).__name__}: {exc}); "
                             f"try `rig recover`") from None
    except Exception as exc:  # noqa: BLE001 - zstandard.ZstdError and friends
        raise RecordingError(f"{p}: damaged recording ({type(exc).__name__}: {exc})") from None


def payload_hash(path: str | Path, skip_topics: tuple[str, ...] = ()) -> tuple[str, int]:
    """sha256 over every message's topic, log time and payload bytes, in log-time order, and
    the message count: two lockstep runs of one profile give the same hash (`rig hash`).
    Metadata (commit, host, date) is not hashed: it says where a run was made, not what."""
    h = hashlib.sha256()
    n = 0
    for topic, msg in iter_raw(path):
        if topic in skip_topics:
            continue
        h.update(topic.encode())
        h.update(msg.log_time.to_bytes(8, "little"))
        h.update(msg.data)
        n += 1
    return h.hexdigest(), n


@gc_paused()
def load_recording(path: str | Path, topics: list[str] | None = None) -> Recording:
    """Read and decode a whole recording (metadata, attachments and messages)."""
    p = _open_checked(path)
    rec = Recording(path=p)
    try:
        with open(p, "rb") as f:
            reader = make_reader(f)
            for md in reader.iter_metadata():
                rec.metadata[md.name] = dict(md.metadata)
            for att in reader.iter_attachments():
                rec.attachments[att.name] = bytes(att.data)
    except Exception as exc:  # noqa: BLE001 - a damaged file raises whatever the mcap reader meets
        raise RecordingError(f"{p}: damaged recording ({type(exc).__name__}: {exc})") from None
    _decode_into(rec, ((topic, m.data, m.log_time) for topic, m in iter_raw(p, topics)))
    return rec


def _decode_into(rec: Recording, messages: Iterable[tuple[str, bytes, int]]) -> None:
    """(topic, payload, log time) into `rec`, as the analysis reads them: each topic's messages
    decoded as its type, in log-time order; one that does not decode is counted in
    `undecodable` (not fatal), the quarantine channels are counted, and topics the rig does
    not know are left out. One message at a time: a long recording is never held twice."""
    times: dict[str, list[int]] = {}
    for topic, data, log_time in messages:
        if topic.startswith("_quarantine/"):  # what the recorder set aside as bad input
            rec.quarantined[topic] = rec.quarantined.get(topic, 0) + 1
            continue
        msg_type = type_for_topic(topic)
        if msg_type is None:
            continue
        try:
            msg = decoder_for(msg_type).decode(data)
        except Exception:  # noqa: BLE001 - a bad message is counted, not fatal
            rec.undecodable[topic] = rec.undecodable.get(topic, 0) + 1
            continue
        rec.topics.setdefault(topic, []).append(msg)
        times.setdefault(topic, []).append(log_time)
    for topic, v in times.items():
        t = np.asarray(v, dtype=np.int64)
        if t.size > 1 and np.any(t[1:] < t[:-1]):  # written out of order: read in log-time order
            order = np.argsort(t, kind="stable")
            rec.topics[topic], t = [rec.topics[topic][i] for i in order], t[order]
        rec.log_times[topic] = t


# -- recovery --------------------------------------------------------------------------
@dataclass
class RecoverResult:
    out_path: Path
    messages: int
    channels: int
    truncated: bool  # the input ended mid-record (what a SIGKILL leaves)
    damaged: str = ""  # not a truncation: a damaged record mid-file, and what was lost after it


def recover(part_path: str | Path, out_path: str | Path | None = None) -> RecoverResult:
    """Rebuild a valid, indexed MCAP from a partial one (e.g. `run.mcap.part`).

    Every complete chunk is kept; the unflushed tail (at most `flush_s` of data) is lost. A
    file that ends mid-record is `truncated` (what a SIGKILL leaves); one whose reading fails
    before its end is `damaged` (a corrupt record mid-file: everything after it is lost, and
    the message says how much). The output never overwrites a file (nor the input).
    """
    src = Path(part_path)
    if not src.is_file():
        raise RecordingError(f"{src}: no such file")
    dst = Path(out_path) if out_path else (
        src.with_suffix("") if src.suffix == PART_SUFFIX else src.with_name(src.stem + ".recovered.mcap"))
    with open(src, "rb") as f:
        if f.read(8) != b"\x89MCAP0\r\n":
            raise RecordingError(f"{src}: not an MCAP file")
    if dst.is_dir():
        raise RecordingError(f"-o {dst}: is a directory; give the output file's name")
    if dst.exists() or dst.is_symlink():
        same = dst.exists() and os.path.samefile(dst, src)
        raise RecordingError(f"-o {dst}: " + ("is the input itself" if same else
                             "exists; will not overwrite it (remove it or choose another -o)"))
    if not dst.parent.is_dir():
        raise RecordingError(f"{dst.parent}: no such directory")
    if not os.access(dst.parent, os.W_OK | os.X_OK):
        raise RecordingError(f"-o {dst}: {dst.parent} is not writable; give another place: "
                             f"rig recover {src} -o OTHER")
    tmp = dst.with_name(dst.name + ".tmp")
    size = src.stat().st_size
    channels: dict[int, int] = {}
    try:
        messages, truncated, damaged = _recover_into(src, tmp, size, channels)
        os.replace(tmp, dst)
    except OSError as exc:  # a full disk, a read-only or failing one: one line, nothing left
        raise RecordingError(f"{dst}: cannot write the recovered file ({exc.strerror}); nothing was "
                             f"written: give another place: rig recover {src} -o OTHER") from None
    finally:
        if tmp.exists():
            tmp.unlink()
    return RecoverResult(out_path=dst, messages=messages, channels=len(channels), truncated=truncated,
                         damaged=damaged)


def _recover_into(src: Path, tmp: Path, size: int, channels: dict[int, int]) -> tuple[int, bool, str]:
    """The records of `src` that read whole, written into `tmp`: (messages, truncated, damaged)."""
    messages, truncated, damaged = 0, False, ""
    schemas: dict[int, int] = {}
    with open(src, "rb") as fin, open(tmp, "wb") as fout:
        writer = LeanWriter(fout, compression=CompressionType.ZSTD)
        writer.start(profile="", library=f"hitl-rig/{__version__} (recovered)")
        try:
            for record in StreamReader(fin, skip_magic=False).records:
                if isinstance(record, Schema):
                    schemas[record.id] = writer.register_schema(
                        name=record.name, encoding=record.encoding, data=record.data)
                elif isinstance(record, Channel):
                    channels[record.id] = writer.register_channel(
                        topic=record.topic, message_encoding=record.message_encoding,
                        schema_id=schemas.get(record.schema_id, 0), metadata=dict(record.metadata))
                elif isinstance(record, McapMessage):
                    if record.channel_id in channels:
                        writer.add_message(channels[record.channel_id], log_time=record.log_time,
                                           data=record.data, publish_time=record.publish_time,
                                           sequence=record.sequence)
                        messages += 1
                elif type(record).__name__ == "Metadata":
                    writer.add_metadata(record.name, dict(record.metadata))
                elif type(record).__name__ == "Attachment":
                    writer.add_attachment(create_time=record.create_time, log_time=record.log_time,
                                          name=record.name, media_type=record.media_type,
                                          data=record.data)
        except OSError:  # writing (a full disk) or reading failed: not the file's damage
            raise
        except Exception as exc:  # noqa: BLE001 - the truncated tail of a killed recorder
            at = fin.tell()
            if at >= size:
                truncated = True
            else:
                damaged = (f"{src} is damaged: a corrupt record ending near byte {at} of {size} (not a "
                           f"truncated tail: {type(exc).__name__}); the {size - at} bytes after "
                           "it are not recovered")
        writer.finish()
    return messages, truncated, damaged


def decode_payload(topic: str, data: bytes) -> Message | None:
    """Decode one payload by its topic's type (None if unknown or malformed)."""
    msg_type = type_for_topic(topic)
    if msg_type is None:
        return None
    try:
        return decoder_for(msg_type).decode(data)
    except Exception:  # noqa: BLE001 - an undecodable message is counted, not fatal
        return None
