"""The errors motonav raises for bad input, under one base a caller can catch.

Every class is a ``ValueError`` (what each per-format error was before the common base), so
existing ``except ValueError`` code keeps working. ``file`` and ``place`` say where the problem
is when the raiser knows: the file, and the place inside it (a byte offset, a message index, a
config key). The message itself already names them for a reader; the attributes are for code.
"""

from __future__ import annotations

from typing import Any


class MotonavError(ValueError):
    """Input motonav refuses: a config, a raw log, a table or a model outside its domain."""

    def __init__(self, *args: Any, file: str | None = None, place: str | int | None = None):
        super().__init__(*args)
        self.file = file
        self.place = place

    def one_line(self) -> str:
        """The message on one line, prefixed with ``file: place:`` when those are known and the
        message does not say them already (what the CLI prints)."""
        msg = " ".join(str(self).split())
        where = [str(w) for w in (self.file, self.place) if w is not None and str(w) not in msg]
        return ": ".join([*where, msg])


class ConfigError(MotonavError):
    """A config refused at start-up; the message names the config key and the problem."""


class InputError(MotonavError):
    """An input file (raw log, companion log, survey) that cannot be read as asked."""


class LogError(InputError):
    """A raw log (MCAP, Crossbow capture, companion log) that cannot be ingested as asked."""


class TableError(MotonavError):
    """A table does not match its canonical schema."""


class ModelError(MotonavError):
    """A model evaluated outside its domain (e.g. no real roll angle)."""
