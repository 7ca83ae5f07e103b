"""Write ROS 2 MCAP logs from numpy payload columns (the simulator's and the tests' logs)."""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from pipeline import __version__
from pipeline.io.ros2 import cdr
from pipeline.io.ros2.msgs import SCHEMAS


# ============================================================================================
# Writer
# ============================================================================================
@dataclass(frozen=True)
class CdrColumns:
    """n messages of one ROS 2 schema kept as columns and encoded a block at a time.

    What keeps :func:`write_ros2_mcap`'s memory bounded on long logs: an encoded ``nav_msgs/Odometry``
    is ~700 B and its Python ``bytes`` as much again, so a 1-hour 1 kHz run's messages held
    whole would take ~10 GB; the columns take ~100 B a message, and a block of encoded rows a few
    MB. ``columns`` are those of :func:`pipeline.io.ros2.cdr.encode`, each an array whose first
    axis has length ``n``, a constant row (a shape without that axis, broadcast), or a callable
    ``f(idx) -> rows`` that computes only the rows asked for (derived columns never held whole).
    """

    schema_name: str
    n: int
    columns: dict[str, Any]
    frame_id: str = ""
    child_frame_id: str = ""

    def __len__(self) -> int:
        return self.n

    def rows(self, idx: np.ndarray) -> np.ndarray:
        """The (len(idx), L) uint8 CDR rows of messages ``idx``."""
        m = idx.size
        spec = cdr.columns_of(self.schema_name)
        cols = {}
        for key, v in self.columns.items():
            if callable(v):
                cols[key] = v(idx)
                continue
            a = np.asarray(v)
            row_shape = spec[key][1] if key in spec else a.shape[1:]
            # A row's shape is a constant; (n, *row) one value per message. Unambiguous even
            # when n equals a row's length.
            if a.shape == row_shape:
                cols[key] = np.broadcast_to(a, (m, *row_shape))
            elif a.shape == (self.n, *row_shape):
                cols[key] = a[idx]
            else:
                raise ValueError(
                    f"{self.schema_name}.{key}: shape {a.shape} is neither one row {row_shape} "
                    f"nor one per message ({self.n}, ...)"
                )
        return cdr.encode(
            self.schema_name, frame_id=self.frame_id, child_frame_id=self.child_frame_id, **cols
        )


@dataclass
class Channel:
    """One topic to write: ``payloads`` as an (n, L) uint8 array, n ``bytes`` or :class:`CdrColumns`.

    ``schema_text`` defaults to :data:`pipeline.io.ros2.msgs.SCHEMAS` ``[schema_name]``.
    """

    topic: str
    schema_name: str
    payloads: np.ndarray | Sequence[bytes] | CdrColumns
    log_time_ns: np.ndarray
    schema_text: str | None = None


def _payload_block(payloads: np.ndarray | Sequence[bytes] | CdrColumns, idx: np.ndarray) -> list:
    """The payloads of messages ``idx`` as ``bytes`` (encoded now for :class:`CdrColumns`)."""
    if isinstance(payloads, CdrColumns):
        return cdr.rows_to_payloads(payloads.rows(idx))
    if isinstance(payloads, np.ndarray):
        return cdr.rows_to_payloads(payloads[idx])
    return [bytes(payloads[j]) for j in idx.tolist()]


def _check_payloads(ch: Channel) -> None:
    if isinstance(ch.payloads, np.ndarray) and (
        ch.payloads.ndim != 2 or ch.payloads.dtype != np.uint8
    ):
        raise ValueError("array payloads must be (n, L) uint8")


#: Messages per channel in one block of :func:`write_ros2_mcap` (encoded, written, released;
#: also the ``progress`` step).
_WRITE_BLOCK = 1 << 13


def write_ros2_mcap(
    path: str | os.PathLike[str],
    channels: list[Channel],
    *,
    chunk_size: int = 1 << 20,
    compression: Literal["zstd", "lz4", "none"] = "zstd",
    metadata: dict[str, str] | None = None,
    progress: Callable[[int, int], None] | None = None,
    **writer_options: Any,
) -> None:
    """Write ``channels`` to a ROS 2 profile MCAP, messages interleaved in log-time order.

    Ties in log time keep channel order, then message order (stable sort), so the output is a
    pure function of the inputs: no wall clock, no random ids, the library string is fixed per
    motonav/mcap version, and metadata keys are sorted. ``writer_options`` go to
    :class:`mcap.writer.Writer` (``use_chunking``, ``index_types``, ``use_summary_offsets``,
    ``use_statistics``, ``repeat_channels``, ``repeat_schemas``, ``enable_crcs``, ...) so tests can
    produce the index-less and unchunked variants that real recorders emit. ``progress(done,
    total)`` is called after every block of messages written (:mod:`pipeline.progress`).

    Memory: messages are merged, encoded (:class:`CdrColumns`) and written a block at a time
    (:func:`_merged_blocks`), so beyond the callers' columns the writer holds one block of
    payloads per channel and each channel's log times.
    """
    from mcap.writer import CompressionType, Writer
    from mcap.writer import __version__ as mcap_version

    comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}
    if compression not in comp:
        raise ValueError(f"compression must be one of {sorted(comp)}, got {compression!r}")
    times = [np.asarray(ch.log_time_ns, dtype=np.int64) for ch in channels]
    for ch, t in zip(channels, times, strict=True):
        _check_payloads(ch)
        if t.ndim != 1 or len(t) != len(ch.payloads):
            raise ValueError(
                f"{ch.topic}: {len(ch.payloads)} payloads but log_time_ns has shape {t.shape}"
            )
        if len(t) and t.min() < 0:
            raise ValueError(f"{ch.topic}: log times must be non-negative (MCAP uses uint64)")
    with open(path, "wb") as fh:
        writer = Writer(fh, chunk_size=chunk_size, compression=comp[compression], **writer_options)
        writer.start(profile="ros2", library=f"motonav/{__version__} mcap-python/{mcap_version}")
        schema_ids: dict[tuple[str, str], int] = {}
        channel_ids: list[int] = []
        for ch in channels:
            text = ch.schema_text if ch.schema_text is not None else SCHEMAS[ch.schema_name]
            key = (ch.schema_name, text)
            if key not in schema_ids:
                schema_ids[key] = writer.register_schema(ch.schema_name, "ros2msg", text.encode())
            channel_ids.append(
                writer.register_channel(ch.topic, "cdr", schema_ids[key], metadata={})
            )
        total = sum(t.size for t in times)
        done = 0
        for block in _merged_blocks(times, _WRITE_BLOCK):
            # One block: every channel's messages up to a common log time, merged stably.
            all_t = np.concatenate([t_blk for _, _, t_blk in block])
            which = np.concatenate([np.full(i.size, c, np.int64) for c, i, _ in block])
            pos = np.concatenate([np.arange(i.size) for _, i, _ in block])
            order = np.argsort(all_t, kind="stable")
            data = {c: _payload_block(channels[c].payloads, i) for c, i, _ in block}
            index = {c: i for c, i, _ in block}
            for t_ns, c, k in zip(
                all_t[order].tolist(), which[order].tolist(), pos[order].tolist(), strict=True
            ):
                writer.add_message(
                    channel_ids[c],
                    log_time=t_ns,
                    data=data[c][k],
                    publish_time=t_ns,
                    sequence=int(index[c][k]) & 0xFFFFFFFF,
                )
            done += order.size
            if progress is not None:
                progress(done, total)
        if metadata:
            writer.add_metadata("motonav", {k: metadata[k] for k in sorted(metadata)})
        writer.finish()


def _merged_blocks(times: list[np.ndarray], per_channel: int):
    """Blocks of the stable log-time merge of the channels' messages, each a list of
    (channel, message indices, their log times) in channel order.

    The messages written are those of one global stable sort by log time (ties: channel order,
    then message order), produced a block at a time: a block takes every message whose time is
    ≤ T, with T the earliest of the channels' ``per_channel``-th next times, so no channel gives
    more than ``per_channel`` messages to a block (more only for messages sharing one time stamp,
    which must stay together to keep the order). A channel whose times are not sorted is walked
    in its own stable sort order (an index array), which is what the global sort does to it.
    """
    order = [
        None if t.size < 2 or bool(np.all(t[1:] >= t[:-1])) else np.argsort(t, kind="stable")
        for t in times
    ]
    ts = [t if o is None else t[o] for t, o in zip(times, order, strict=True)]
    pos = [0] * len(ts)
    while any(p < t.size for p, t in zip(pos, ts, strict=True)):
        ends = [
            t[p + per_channel] for p, t in zip(pos, ts, strict=True) if p + per_channel < t.size
        ]
        limit = min(ends) if ends else None
        block = []
        for c, t in enumerate(ts):
            p = pos[c]
            e = t.size if limit is None else int(np.searchsorted(t, limit, side="right"))
            if e > p:
                idx = np.arange(p, e) if order[c] is None else order[c][p:e]
                block.append((c, idx, t[p:e]))
                pos[c] = e
        yield block
