"""File hashes for provenance: BLAKE3 for the raw logs a table is made from, SHA-256 for archives.

Why two: the ingest stages hash every byte of a raw log as they read it, so the hash is part of
the cost of ingest. SHA-256 runs at 1.2 GB/s on one core here even with SHA-NI: 62-69 ns of the
MCAP ingest's ≈ 310-340 ns per Imu message (``benchmarks/bench_mcap_ingest.py``). BLAKE3, as
cryptographic, runs at 6.5 GB/s on a warm file, 19-28 ns per message in that benchmark. A table's ``source_blake3`` is checked with ``b3sum FILE``. The archive manifest keeps
SHA-256 for every file, which ``sha256sum -c`` checks on any machine, and adds the BLAKE3 of each
raw input so a table's provenance can be matched to the archived log.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import blake3

#: name of the raw-log hash in provenance: the key is ``source_<SOURCE_HASH>``.
SOURCE_HASH = "blake3"


def source_hasher() -> blake3.blake3:
    """A fresh hash object for a raw log (``update``/``hexdigest``, like ``hashlib``'s).

    One thread (``max_threads=1``): an ingest job runs on one core. Imported here, not at module
    level: :mod:`pipeline.archive` builds the CLI's parser from the standard library alone.
    """
    import blake3

    return blake3.blake3(max_threads=1)


def source_hash_file(path: str | Path) -> str:
    """Hex BLAKE3 of a file, read in blocks into one reused buffer (no file-sized memory).

    The MCAP ingest does not call this: :func:`pipeline.io.mcap.read_topics` feeds the
    hash from the reads that decode (``digest=``), so a log is read once.
    """
    with open(path, "rb", buffering=0) as f:
        return hashlib.file_digest(f, source_hasher).hexdigest()


def sha256_file(path: str | Path) -> str:
    """Hex SHA-256 of a file, read in blocks (no file-sized memory)."""
    with open(path, "rb", buffering=0) as f:
        return hashlib.file_digest(f, "sha256").hexdigest()
