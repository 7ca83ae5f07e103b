"""The common error base: every per-format error is a MotonavError (and still a ValueError), and
the CLI prints a refused input as one line with no traceback."""

from __future__ import annotations

import pytest

from pipeline.cli import main
from pipeline.core.roll import RollDomainError
from pipeline.errors import ConfigError, InputError, LogError, ModelError, MotonavError, TableError
from pipeline.io.companion_log import ClockOffsetError, CompanionLogError
from pipeline.io.crossbow import CrossbowError
from pipeline.io.mcap import McapIngestError
from pipeline.io.ros2.cdr import CdrEncodingError
from pipeline.io.survey import SurveyFormatError
from pipeline.stages.stream_sanity import TimingError


@pytest.mark.parametrize(
    ("cls", "base"),
    [
        (McapIngestError, LogError),
        (CrossbowError, LogError),
        (CompanionLogError, LogError),
        (ClockOffsetError, LogError),
        (CdrEncodingError, LogError),
        (TimingError, LogError),
        (SurveyFormatError, InputError),
        (RollDomainError, ModelError),
        (TableError, MotonavError),
        (ConfigError, MotonavError),
    ],
)
def test_every_error_under_the_base(cls: type, base: type) -> None:
    assert issubclass(cls, base)
    assert issubclass(cls, MotonavError)
    assert issubclass(cls, ValueError)  # existing `except ValueError` keeps catching them


def test_file_and_place_carried() -> None:
    e = LogError("bad chunk CRC", file="a.mcap", place=4096)
    assert (e.file, e.place) == ("a.mcap", 4096)
    assert str(e) == "bad chunk CRC"  # the message is unchanged
    assert e.one_line() == "a.mcap: 4096: bad chunk CRC"
    # Not repeated when the message says it already; several lines become one.
    assert LogError("a.mcap: no\nmessages", file="a.mcap").one_line() == "a.mcap: no messages"


def test_cli_prints_one_line(tmp_path, capsys) -> None:
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not an mcap file at all")
    assert main(["inspect", str(bad)]) != 0
    err = capsys.readouterr().err
    assert err.startswith("motonav inspect: error: ")
    assert err.count("\n") == 1
    assert "Traceback" not in err
