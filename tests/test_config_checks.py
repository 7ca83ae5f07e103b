"""Start-up config checks (pipeline.workflow): non-finite floats, run ids, short schema errors."""

from __future__ import annotations

import copy
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from _campaigns import tiny_config

from pipeline.errors import ConfigError
from pipeline.workflow import check_finite, check_runs, validate_config

ROOT = Path(__file__).resolve().parents[1]
SCHEMA = ROOT / "config" / "schema.yaml"


def _float_keys(obj, path=()):
    """Paths of every float in a config (dict keys and list indices)."""
    if isinstance(obj, float):
        yield path
    elif isinstance(obj, dict):
        for k, v in obj.items():
            yield from _float_keys(v, (*path, k))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _float_keys(v, (*path, i))


def _set(obj, path, value):
    for p in path[:-1]:
        obj = obj[p]
    obj[path[-1]] = value


def test_every_float_of_the_default_config_is_checked(default_config: dict) -> None:
    keys = list(_float_keys(default_config))
    assert len(keys) > 20  # the walk reaches the nested sections, not just the top
    check_finite(default_config)  # the shipped config passes
    for path in keys:
        for bad in (math.nan, math.inf, -math.inf):
            cfg = copy.deepcopy(default_config)
            _set(cfg, path, bad)
            with pytest.raises(ConfigError) as err:
                check_runs(cfg)  # before any file check: these inputs need not exist
            name = ".".join(f"[{p}]" if isinstance(p, int) else p for p in path)
            assert f"config key {name.replace('.[', '[')}:" in str(err.value), str(err.value)


@pytest.mark.parametrize("run_id", ["a\n", "a\nb", " a", "a/b", ""])
def test_run_id_is_refused_unless_letters_digits_dash_underscore(run_id: str) -> None:
    cfg = tiny_config()
    validate_config(cfg, SCHEMA)  # defaults filled
    cfg["runs"] = {run_id: cfg["runs"]["a"], **cfg["runs"]}
    if run_id == "a\n":
        validate_config(copy.deepcopy(cfg), SCHEMA)  # the schema's ^...$ pattern lets it by
    with pytest.raises(ConfigError, match="run id") as err:
        check_runs(cfg)
    assert repr(run_id) in str(err.value)


def test_a_good_run_id_passes_the_id_check() -> None:
    cfg = tiny_config()
    validate_config(cfg, SCHEMA)
    check_runs(cfg)  # simulated runs: no file needed


@pytest.mark.parametrize(
    ("patch", "key", "word"),
    [
        ({"bogus_top": 1}, "(top level)", "bogus_top"),
        ({"runs": {"a": {"bogus": 1}}}, "runs.a", "bogus"),
        ({"navigate": {"lambda": "big"}}, "navigate.lambda", "big"),
    ],
)
def test_schema_error_is_short_and_names_the_key(patch: dict, key: str, word: str) -> None:
    cfg = tiny_config()
    for k, v in patch.items():
        if k == "runs":
            cfg["runs"]["a"].update(v["a"])
        else:
            cfg[k] = v
    with pytest.raises(ConfigError) as err:
        validate_config(cfg, SCHEMA)
    msg = str(err.value)
    assert f"config key {key}:" in msg and word in msg
    assert len(msg.splitlines()) <= 3, msg


def _snakemake(wd: Path, cfg: dict) -> subprocess.CompletedProcess:
    (wd / "c.yaml").write_text(yaml.safe_dump(cfg))
    cmd = [sys.executable, "-m", "snakemake", "-s", str(ROOT / "Snakefile")]
    cmd += ["--directory", str(wd), "--cores", "1", "-n", "--configfile", "c.yaml"]
    return subprocess.run(cmd, capture_output=True, text=True, cwd=wd)


@pytest.mark.e2e
@pytest.mark.parametrize(
    ("edit", "expected"),
    [
        (lambda c: c["survey"].update(road_width_m=math.nan), "survey.road_width_m"),
        (lambda c: c.setdefault("navigate", {}).update({"lambda": math.inf}), "navigate.lambda"),
        (lambda c: c["runs"].update({"a\n": c["runs"].pop("a")}), "run id"),
        (lambda c: c.update(bogus_top=1), "bogus_top"),
        (lambda c: c["runs"]["a"].update(bogus=1), "bogus"),
    ],
)
def test_snakemake_refuses_at_start_up_briefly(tmp_path: Path, edit, expected: str) -> None:
    cfg = json.loads(json.dumps(tiny_config()))
    edit(cfg)
    res = _snakemake(tmp_path, cfg)
    out = res.stdout + res.stderr
    assert res.returncode != 0 and expected in out
    # one short error, not the schema: before, an unknown key printed 1295 lines
    assert len(out.splitlines()) < 40, out[-3000:]
    assert not (tmp_path / "results").exists() and not (tmp_path / "raw").exists()


def test_command_line_numbers_become_numbers() -> None:
    """``--config sweep='{lambda: {start: 1.0}}'`` arrives as strings (YAML BaseLoader)."""
    from pipeline.workflow import coerce_to_schema

    schema = yaml.safe_load(SCHEMA.read_text())
    cfg = {
        "runs": {"a": {"direction": "cw", "input": "x", "simulate": {"seed": "7"}}},
        "sweep": {"lambda": {"start": "1.0", "stop": "1.3", "step": "0.01"}},
        "condition": {"use_reference": "true", "bias": "auto"},
        "campaign": {"name": "1.5"},  # a string where the schema wants one stays a string
    }
    coerce_to_schema(cfg, schema)
    assert cfg["sweep"]["lambda"] == {"start": 1.0, "stop": 1.3, "step": 0.01}
    assert cfg["runs"]["a"]["simulate"]["seed"] == 7
    assert cfg["condition"]["use_reference"] is True and cfg["condition"]["bias"] == "auto"
    assert cfg["campaign"]["name"] == "1.5"


def test_readme_sweep_override_keeps_the_default_campaign(tmp_path: Path) -> None:
    """The README's override works with Snakemake 9 and keeps the default campaign's runs."""
    cmd = [sys.executable, "-m", "snakemake", "-s", str(ROOT / "Snakefile"), "--cores", "1"]
    cmd += ["sweep", "-n", "-p", "--config", "sweep={lambda: {start: 1.0, stop: 1.3, step: 0.01}}"]
    res = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp_path)
    assert res.returncode == 0, res.stdout + res.stderr
    default = yaml.safe_load((ROOT / "config" / "config.yaml").read_text())
    for run in default["runs"]:
        assert f"raw/simulated/{run}.mcap" in res.stdout
    assert '"lambda": {"start": 1.0, "step": 0.01, "stop": 1.3}' in res.stdout


@pytest.mark.parametrize(
    ("content", "word"),
    [
        (None, "file not found"),
        (b"\xff\xfe garbage", "road.csv"),
        (b"east_m,north_m\n1,2\n", "road.csv"),
    ],
)
def test_survey_file_is_parsed_at_start_up(tmp_path: Path, content, word: str) -> None:
    cfg = tiny_config()
    survey = tmp_path / "road.csv"
    if content is not None:
        survey.write_bytes(content)
    cfg["survey"] = {"type": "file", "path": str(survey), "road_width_m": 7.0}
    validate_config(cfg, SCHEMA)
    with pytest.raises((ConfigError, FileNotFoundError, ValueError)) as e:
        check_runs(cfg)
    assert "survey.path" in str(e.value)
    assert word in str(e.value)


def test_config_elsewhere_keeps_the_schema(tmp_path) -> None:
    """A config outside config/ is validated with the package's schema (defaults filled), not a
    schema.yaml that would have to sit beside it."""
    from pipeline.config import load_config, schema_path

    mine = tmp_path / "mine.yaml"
    mine.write_text((ROOT / "config" / "config.yaml").read_text())
    assert schema_path() == SCHEMA.resolve()
    cfg = load_config(mine)
    assert "wheel_radius_m" in cfg["ingest"]  # a default the schema fills
