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
@dataclass
class Channel:
    """One topic to write: ``payloads`` as an (n, L) uint8 array or n ``bytes``.

    ``schema_text`` defaults to :data:`pipeline.io.ros2.msgs.SCHEMAS` ``[schema_name]``.
    """

    topic: str
    schema_name: str
    payloads: np.ndarray | Sequence[bytes]
    log_time_ns: np.ndarray
    schema_text: str | None = None


def _payload_list(payloads: np.ndarray | Sequence[bytes]) -> list[bytes]:
    if isinstance(payloads, np.ndarray):
        if payloads.ndim != 2 or payloads.dtype != np.uint8:
            raise ValueError("array payloads must be (n, L) uint8")
        return cdr.rows_to_payloads(payloads)
    return [bytes(p) for p in payloads]


#: Messages written between two ``progress`` calls of :func:`write_ros2_mcap`.
_WRITE_BLOCK = 1 << 16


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
    """
    from mcap.writer import CompressionType, Writer
    from mcap.writer import __version__ as mcap_version

    comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}
    if compression not in comp:
        raise ValueError(f"compression must be one of {sorted(comp)}, got {compression!r}")
    payload_lists = [_payload_list(ch.payloads) for ch in channels]
    times = [np.asarray(ch.log_time_ns, dtype=np.int64) for ch in channels]
    for ch, pl, t in zip(channels, payload_lists, times, strict=True):
        if t.ndim != 1 or len(t) != len(pl):
            raise ValueError(f"{ch.topic}: {len(pl)} payloads but log_time_ns has shape {t.shape}")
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
        if channels:
            all_t = np.concatenate(times)
            which = np.concatenate([np.full(len(t), i, np.int64) for i, t in enumerate(times)])
            index = np.concatenate([np.arange(len(t)) for t in times])
            order = np.argsort(all_t, kind="stable")
            for b in range(0, order.size, _WRITE_BLOCK):
                o = order[b : b + _WRITE_BLOCK]
                for t_ns, c, j in zip(
                    all_t[o].tolist(), which[o].tolist(), index[o].tolist(), strict=True
                ):
                    writer.add_message(
                        channel_ids[c],
                        log_time=t_ns,
                        data=payload_lists[c][j],
                        publish_time=t_ns,
                        sequence=j & 0xFFFFFFFF,
                    )
                if progress is not None:
                    progress(b + o.size, order.size)
        if metadata:
            writer.add_metadata("motonav", {k: metadata[k] for k in sorted(metadata)})
        writer.finish()
