"""File hashes for provenance: the SHA-256 of raw logs, configs and archived files."""

from __future__ import annotations

import hashlib
from pathlib import Path


def sha256_file(path: str | Path) -> str:
    """Hex SHA-256 of a file, read in blocks into one reused buffer (no file-sized memory).

    The MCAP ingest does not call this: :func:`pipeline.io.mcap_ros2.read_topics` feeds the
    hash from the reads that decode (``digest=``), so a log is read once.
    """
    with open(path, "rb", buffering=0) as f:
        return hashlib.file_digest(f, "sha256").hexdigest()
