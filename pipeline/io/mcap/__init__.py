"""Read and write ROS 2 MCAP logs as numpy columns — fast, honest about damage, reproducible.

Why not just ``mcap.reader``: its per-record Python objects cap ingest at ≈150 k msg/s raw and
≈40 k msg/s decoded, and on index-less files its fallback reader silently skips CRC checks and
(with ``log_time_order=True``) loads the whole file into a list. Here we walk the file ourselves:

* **Indexed files** (footer + summary with chunk indexes): only chunks holding the wanted channel
  are read; the chunk's MessageIndex gives every message offset, so decompress → CRC → a
  strided numpy view over the decompressed buffer → :func:`pipeline.io.ros2.cdr.decode_rows`. No
  Python work per message.
* **Anything else** (no summary, no chunk index, unchunked, truncated): a single linear pass over
  the top-level records. Chunks are buffered until their trailing MessageIndex records (if any)
  have been read; without them, the chunk's record sequence is walked with a run-length walker
  that jumps over runs of equal-length message records with vectorised checks.

Every chunk we decode has its ``uncompressed_crc`` checked (0 = "not computed", recorded as
such), on indexed *and* index-less files; unchunked files get the DataEnd data-section CRC. A
chunk that fails (CRC mismatch, undecompressable, malformed records) is dropped and counted, and
reading goes on. A file cut short is salvaged up to the last complete top-level record, and the
stats say where reading stopped. Memory is proportional to the output plus one chunk.

Byte layout reference: the MCAP specification (``foxglove/mcap``,
``docs/specification/README.md``).

Modules, bottom up: :mod:`.types` (opcodes, limits, result types, errors) < :mod:`.records`
(record parsing, decompression) < :mod:`.codecs` (per-channel decoding) < :mod:`.collector`
(messages into columns) < :mod:`.passes` (indexed read, linear scan) < :mod:`.reader` (the public
API); :mod:`.writer` stands alone.
"""

from pipeline.io.mcap.reader import (
    TopicRequest,
    cdr_name_equal,
    inspect,
    read_topic,
    read_topics,
    summary_topics,
)
from pipeline.io.mcap.types import McapIngestError, ReadStats, TopicData
from pipeline.io.mcap.writer import CdrColumns, Channel, write_ros2_mcap

__all__ = [
    "CdrColumns",
    "Channel",
    "McapIngestError",
    "ReadStats",
    "TopicData",
    "TopicRequest",
    "cdr_name_equal",
    "inspect",
    "read_topic",
    "read_topics",
    "summary_topics",
    "write_ros2_mcap",
]
