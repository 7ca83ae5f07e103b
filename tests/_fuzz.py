"""How long the hypothesis fuzz tests run.

CI runs each with its default number of examples. For a longer campaign, either pass
``--fuzz-examples N`` to pytest (every fuzz test then runs exactly N; select them with
``-m fuzz``), or set ``MOTONAV_FUZZ_EXAMPLES`` (e.g. 20000): every fuzz test then runs at least
that many. The option wins over the variable.
"""

from __future__ import annotations

import os

# Set by tests/conftest.py from ``--fuzz-examples`` before the test modules are imported (their
# ``@settings`` read it at import).
option: int | None = None


def fuzz_examples(default: int) -> int:
    """``--fuzz-examples``, else ``default`` or ``MOTONAV_FUZZ_EXAMPLES`` when that is larger."""
    if option is not None:
        return option
    return max(default, int(os.environ.get("MOTONAV_FUZZ_EXAMPLES", "0")))
