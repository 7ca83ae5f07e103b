"""How long the hypothesis fuzz tests run.

CI runs each with its default number of examples. For a longer campaign, set
``MOTONAV_FUZZ_EXAMPLES`` (e.g. 20000): every fuzz test then runs at least that many.
"""

from __future__ import annotations

import os


def fuzz_examples(default: int) -> int:
    """``default``, or ``MOTONAV_FUZZ_EXAMPLES`` when that is larger."""
    return max(default, int(os.environ.get("MOTONAV_FUZZ_EXAMPLES", "0")))
