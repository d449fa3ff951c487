"""The mcap library's `Writer` with a lean message path: the same file, byte for byte.

    writer = LeanWriter(stream, chunk_size=1 << 20, compression=CompressionType.ZSTD)
    writer.add_message(channel_id, log_time=..., data=..., publish_time=..., sequence=...)

`Writer.add_message` builds a `Message` record object and writes it field by field (nine
struct.pack and BytesIO calls, a seek back to patch the length): ~5 us a message in Python,
the largest part of writing a lockstep recording (22 668 messages in a 20 s step_mpc flight).
`LeanWriter.add_message` keeps the same statistics and message index and writes the record
as one struct.pack plus the payload, ~1.5 us; a chunk's message indexes are one struct.pack
each too. Everything else (header, schemas, channels,
metadata, attachments, chunking, compression, indexes, summary) is the library's own code.

It reaches into the Writer's private state (its statistics and chunk builder), so it is
checked: if this mcap version does not have them, `LeanWriter` is the plain `Writer`
(`lean` is False), and tests/test_record.py proves the files are identical either way.

    @gc_paused()          # reading: decode a recording without the cyclic GC
    def load_recording(...): ...
"""

from __future__ import annotations

import gc
import struct
from collections.abc import Iterator
from contextlib import contextmanager
from itertools import chain
from typing import Any

from mcap._chunk_builder import ChunkBuilder
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import MessageIndex
from mcap.writer import Writer

_MESSAGE = struct.Struct("<BQHIQQ")  # opcode, record length, channel, sequence, log, publish time
_MESSAGE_FIXED = 2 + 4 + 8 + 8  # the record's bytes before the payload


class _MessageIndex(MessageIndex):
    """A chunk's MessageIndex record written in one struct.pack (the library's writes two
    struct.pack calls per message: a third of the time spent closing a chunk)."""

    def write(self, stream: RecordBuilder) -> None:
        n = len(self.records)
        stream.write(struct.pack(f"<BQHI{2 * n}Q", Opcode.MESSAGE_INDEX, 2 + 4 + 16 * n,
                                 self.channel_id, 16 * n, *chain.from_iterable(self.records)))


class LeanWriter(Writer):
    """A `Writer` whose `add_message` writes the Message record in one go (module doc)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        chunk = getattr(self, "_Writer__chunk_builder", None)
        stats = getattr(self, "_Writer__statistics", None)
        finalize = getattr(self, "_Writer__maybe_finalize_chunk", None)
        self.lean = (type(chunk) is ChunkBuilder and finalize is not None
                     and all(hasattr(stats, a) for a in (
                         "message_count", "message_start_time", "message_end_time",
                         "channel_message_counts"))
                     and all(hasattr(chunk, a) for a in (
                         "message_indices", "message_start_time", "message_end_time",
                         "num_messages", "record_writer")))
        if self.lean:
            self._chunk, self._stats, self._finalize = chunk, stats, finalize

    def add_message(self, channel_id: int, log_time: int, data: bytes, publish_time: int,
                    sequence: int = 0) -> None:
        if not self.lean:
            super().add_message(channel_id, log_time, data, publish_time, sequence)
            return
        st = self._stats  # what Writer.add_message keeps, in the same order
        if st.message_count == 0 or log_time < st.message_start_time:
            st.message_start_time = log_time
        st.message_end_time = max(log_time, st.message_end_time)
        st.channel_message_counts[channel_id] += 1
        st.message_count += 1
        cb = self._chunk  # what ChunkBuilder.add_message keeps
        if cb.num_messages == 0 or log_time < cb.message_start_time:
            cb.message_start_time = log_time
        cb.message_end_time = max(log_time, cb.message_end_time)
        rw = cb.record_writer
        index = cb.message_indices.get(channel_id)
        if index is None:
            index = cb.message_indices[channel_id] = _MessageIndex(channel_id=channel_id, records=[])
        index.records.append((log_time, rw.count))
        cb.num_messages += 1
        rw.write(_MESSAGE.pack(Opcode.MESSAGE, _MESSAGE_FIXED + len(data), channel_id, sequence,
                               log_time, publish_time))
        rw.write(data)
        self._finalize()


@contextmanager
def gc_paused() -> Iterator[None]:
    """No cyclic GC while a recording is decoded: its tens of thousands of new messages set
    off collections that walk every live object (half of the decode time of a 20 s flight),
    and decoded messages form no cycles. A context manager and a decorator."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()
