"""The campaign archive: complete, byte-reproducible, and re-runnable into the same bytes.

(The symbolic-link tests at the end build archives of hand-made folders, without Snakemake.)

A tiny campaign (two simulated half laps) runs in a temporary folder and is archived: by the
Snakefile's ``archive`` target where the Snakefile has one, else by ``python -m pipeline.archive``
after ``snakemake``. The archive is checked against its MANIFEST.json, built again (also from a
copy of the campaign folder elsewhere) into the same bytes, and unpacked into a fresh folder where
the workflow re-runs from the unpacked code, config and raw inputs alone; every result and figure
must come out byte-identical to the archived one.
"""

from __future__ import annotations

import hashlib
import json
import os
import platform
import re
import shutil
import subprocess
import sys
import tarfile
from pathlib import Path
from types import SimpleNamespace

import blake3
import pytest
from _campaigns import SHARED_TINY, shared_campaign

from pipeline.archive import EXCLUDED_RESULTS, MANIFEST, PACKAGES, _load_configfiles, build
from pipeline.io.tables import read_table

ROOT = Path(__file__).resolve().parents[1]
HAS_RULE = re.search(r"^rule archive:", (ROOT / "Snakefile").read_text(), re.M) is not None
RUNS = ("a", "b")
TINY = SHARED_TINY
OUT = "reports/campaign.tar.gz"


def sha256(b: bytes) -> str:
    return hashlib.sha256(b).hexdigest()


def run(cmd: list[str], cwd: Path, env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, capture_output=True, text=True, cwd=cwd, env=env)


def snakemake(snakefile: Path, workdir: Path, *args: str, env: dict | None = None):
    cmd = [sys.executable, "-m", "snakemake", "-s", str(snakefile), "--directory", str(workdir)]
    return run([*cmd, "--cores", "2", *args], workdir, env)


def archive_cli(workdir: Path, *args: str) -> subprocess.CompletedProcess:
    return run([sys.executable, "-m", "pipeline.archive", "--code-dir", str(ROOT), *args], workdir)


def members(path: Path) -> dict[str, tarfile.TarInfo]:
    with tarfile.open(path, "r:gz") as tar:
        return {m.name: m for m in tar.getmembers()}


def contents(path: Path) -> dict[str, bytes]:
    """Archive member name (without the top folder) -> bytes, for regular files."""
    with tarfile.open(path, "r:gz") as tar:
        return {
            m.name.split("/", 1)[1]: tar.extractfile(m).read()
            for m in tar.getmembers()
            if m.isreg()
        }


def campaign_files(folder: Path) -> dict[str, bytes]:
    """results/ (less logs and benchmarks) and reports/ (less archives) of a campaign folder."""
    out = {}
    for top in ("results", "reports"):
        for f in sorted((folder / top).rglob("*")):
            rel = f.relative_to(folder).as_posix()
            if not f.is_file() or (top == "results" and rel.split("/")[1] in EXCLUDED_RESULTS):
                continue
            if top == "reports" and f.name.endswith(".tar.gz"):
                continue
            out[rel] = f.read_bytes()
    return out


@pytest.fixture(scope="module")
def archived(tmp_path_factory) -> SimpleNamespace:
    # The documented target (`snakemake archive`) on the session's shared tiny campaign.
    assert HAS_RULE, "the Snakefile has no archive rule"
    wd = shared_campaign(tmp_path_factory)
    path = wd / OUT
    with tarfile.open(path, "r:gz") as tar:
        top = tar.getmembers()[0].name.split("/", 1)[0]
        manifest = json.loads(tar.extractfile(f"{top}/{MANIFEST}").read())
    return SimpleNamespace(wd=wd, path=path, top=top, manifest=manifest)


@pytest.mark.e2e
def test_manifest_lists_every_file_with_its_sha256(archived):
    m, ms = archived.manifest, members(archived.path)
    assert archived.top == "tiny" and m["campaign"] == "tiny"
    names = list(ms)
    assert names == sorted(names), "members must be in sorted order"
    for ti in ms.values():
        assert ti.name.startswith("tiny/") and (ti.isreg() or ti.issym())
        assert (ti.mtime, ti.uid, ti.gid, ti.uname, ti.gname) == (m["mtime"], 0, 0, "", "")
        assert ti.mode in (0o644, 0o755, 0o777)
    files = contents(archived.path)
    listed = {f["path"]: f for f in m["files"]}
    assert set(listed) == set(files) - {MANIFEST}
    for name, f in listed.items():
        assert f["sha256"] == sha256(files[name]) and f["size"] == len(files[name]), name
    kinds = {}
    for f in m["files"]:
        kinds.setdefault(f["kind"], set()).add(f["path"])
    assert {"Snakefile", "pipeline/__init__.py", "pipeline/cli.py", "config/schema.yaml"} <= kinds[
        "code"
    ]
    assert {f"raw/simulated/{r}.mcap" for r in RUNS} == kinds["raw"]

    # results and report: everything of the campaign folder, nothing else, same bytes
    expect = campaign_files(archived.wd)
    got = {k: v for k, v in files.items() if k.startswith(("results/", "reports/"))}
    assert set(got) == set(expect)
    assert all(got[k] == expect[k] for k in expect)
    assert {"reports/index.html", "reports/sweep_lambda.png", "results/metrics.csv"} <= set(got)
    assert not any(k.startswith(("results/logs/", "results/benchmarks/")) for k in files)
    assert not any(k.endswith(".tar.gz") for k in files)

    # raw inputs: the sha256 of every log the config names, and the BLAKE3 the tables name
    for r in RUNS:
        raw = m["raw_inputs"][r]["log"]
        assert raw["path"] == f"raw/simulated/{r}.mcap" and raw["produced_by"] == "rule simulate"
        data = (archived.wd / raw["path"]).read_bytes()
        assert raw["sha256"] == sha256(data)
        assert raw["blake3"] == blake3.blake3(data).hexdigest()
        imu_meta = read_table(archived.wd / f"results/{r}/imu.parquet", "imu")[1]
        assert imu_meta["provenance"]["source_blake3"] == raw["blake3"]

    # the validated config that ran (schema defaults filled in, run order kept) and its YAML
    cfg = json.loads(files["campaign/config.json"])
    assert cfg == _load_configfiles([archived.wd / "tiny.yaml"], ROOT / "config" / "schema.yaml")
    assert list(cfg["runs"]) == list(RUNS) and "condition" in cfg  # a default-only section
    assert m["config"]["configfiles"] == [
        {"given": "tiny.yaml", "archived_as": "campaign/configfiles/tiny.yaml"}
    ]
    assert files["campaign/configfiles/tiny.yaml"] == (archived.wd / "tiny.yaml").read_bytes()

    # environment and code version
    env = m["environment"]
    assert env["python"] == platform.python_version() and env["platform"]
    assert all(env["packages"][p] for p in PACKAGES), env["packages"]
    git = m["code"]["git"]
    head = run(["git", "rev-parse", "HEAD"], ROOT)
    if head.returncode == 0:
        assert git["commit"] == head.stdout.strip()
        assert isinstance(git["dirty"], bool)
        assert git["dirty"] == bool(git["modified"] or git["untracked"])
        assert ("campaign/git-diff-HEAD.patch" in files) == bool(git["modified"])
    else:
        assert git is None


@pytest.mark.e2e
def test_the_same_campaign_gives_the_same_archive_bytes(archived, tmp_path):
    raw = archived.path.read_bytes()
    assert raw[:3] == b"\x1f\x8b\x08" and raw[3] & 0x08 == 0, "gzip with no file name"
    assert raw[4:8] == b"\0\0\0\0", "gzip mtime must be 0"
    cfg = contents(archived.path)["campaign/config.json"].decode()
    # again, in the same folder
    again = tmp_path / "again.tar.gz"
    args = ("--config-json", cfg, "--configfile", "tiny.yaml")
    res = archive_cli(archived.wd, *args, "--out", str(again))
    assert res.returncode == 0, res.stderr[-2000:]
    # and from a copy of the campaign folder elsewhere (copy2 keeps the files' times)
    elsewhere = tmp_path / "elsewhere" / "camp"
    shutil.copytree(archived.wd, elsewhere, ignore=shutil.ignore_patterns(".snakemake"))
    (elsewhere / OUT).unlink()
    res = archive_cli(elsewhere, *args, "--out", OUT)
    assert res.returncode == 0, res.stderr[-2000:]
    for other in (again, elsewhere / OUT):
        if other.read_bytes() != raw:  # say which member differs (e.g. code edited meanwhile)
            a, b = contents(archived.path), contents(other)
            diff = sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))
            pytest.fail(f"{other} differs from the first archive in {diff}")


@pytest.mark.e2e
@pytest.mark.slow  # the whole campaign again, its kernels compiled afresh from the archive
def test_rerun_from_the_unpacked_archive_gives_the_same_bytes(archived, tmp_path):
    archived_files = contents(archived.path)
    dest = tmp_path / "unpacked"
    with tarfile.open(archived.path, "r:gz") as tar:
        if hasattr(tarfile, "data_filter"):
            tar.extractall(dest, filter="data")
        else:  # pragma: no cover - Python < 3.11.4
            tar.extractall(dest)
    u = dest / archived.top
    shutil.rmtree(u / "results")
    shutil.rmtree(u / "reports")

    # The same Python, nothing installed: PYTHONPATH puts the unpacked package first, and a
    # `motonav` wrapper on PATH records which `pipeline` every job imported.
    bindir = tmp_path / "bin"
    bindir.mkdir()
    wrapper = bindir / "motonav"
    wrapper.write_text(
        f"#!{sys.executable}\n"
        "import os, sys\nimport pipeline\n"
        "with open(os.environ['MOTONAV_IMPORT_LOG'], 'a') as f:\n"
        "    f.write(pipeline.__file__ + '\\n')\n"
        "from pipeline.cli import main\nsys.exit(main())\n"
    )
    wrapper.chmod(0o755)
    log = tmp_path / "imports.log"
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(u), *filter(None, [env.get("PYTHONPATH")])])
    env["PATH"] = os.pathsep.join([str(bindir), env.get("PATH", "")])
    env["MOTONAV_IMPORT_LOG"] = str(log)
    probe = run([sys.executable, "-c", "import pipeline; print(pipeline.__file__)"], u, env)
    assert Path(probe.stdout.strip()).resolve() == (u / "pipeline" / "__init__.py").resolve()

    res = snakemake(u / "Snakefile", u, "--configfile", "campaign/config.json", env=env)
    assert res.returncode == 0, res.stderr[-3000:]
    assert not (u / "results" / "logs" / "simulate").exists(), "raw inputs must not be remade"
    imported = log.read_text().split()
    assert len(imported) >= 2 * 6, imported  # ingest ... report_run for each run, and more
    assert all(Path(p).resolve().is_relative_to(u.resolve()) for p in imported), imported

    for r in RUNS:
        raw = archived.manifest["raw_inputs"][r]["log"]
        assert sha256((u / raw["archived_as"]).read_bytes()) == raw["sha256"]
    again = campaign_files(u)
    before = {k: v for k, v in archived_files.items() if k.startswith(("results/", "reports/"))}
    assert set(again) == set(before)
    differ = sorted(k for k in before if again[k] != before[k])
    assert not differ, f"not byte-identical after the re-run: {differ}"
    pngs = [k for k in before if k.endswith(".png")]
    assert len(pngs) >= len(RUNS) + 1


# ------------------------------------------------------------------- symbolic links
def _folders(tmp_path: Path) -> SimpleNamespace:
    """A code folder (no git), a campaign folder with a report, and a folder outside both."""
    code, wd, outside = tmp_path / "code", tmp_path / "campaign", tmp_path / "outside"
    for d in (code / "pipeline", wd / "raw", wd / "results" / "a", wd / "reports", outside):
        d.mkdir(parents=True)
    (code / "Snakefile").write_text("# rules\n")
    (code / "pipeline" / "stage.py").write_text("X = 1\n")
    (wd / "reports" / "index.html").write_text("<html></html>\n")
    (wd / "results" / "a" / "track.csv").write_text("t,x\n0,1\n")
    (outside / "secret.txt").write_text("not part of the campaign\n")
    (outside / "far.mcap").write_bytes(b"far log bytes")
    (outside / "dir").mkdir()
    (outside / "dir" / "f.bin").write_bytes(b"in a linked directory")
    return SimpleNamespace(code=code, wd=wd, outside=outside)


def _config(**inputs: str) -> dict:
    return {"campaign": {"name": "links"}, "runs": {r: {"input": p} for r, p in inputs.items()}}


def _build(f: SimpleNamespace, config: dict) -> Path:
    out = f.wd / "reports" / "campaign.tar.gz"
    build(out, config=config, workdir=f.wd, code_dir=f.code, prefix="links")
    return out


def _extract(archive: Path, dest: Path) -> dict[str, bytes]:
    """Unpack with the "data" filter (which refuses links out of the folder, device files ...)
    and return relative path -> bytes; fails if the archive holds anything but files and
    folders."""
    with tarfile.open(archive, "r:gz") as tar:
        kinds = {m.name: (m.isreg() or m.isdir()) for m in tar.getmembers()}
        assert all(kinds.values()), [n for n, ok in kinds.items() if not ok]
        tar.extractall(dest, filter="data")
    top = dest / "links"
    return {
        p.relative_to(top).as_posix(): p.read_bytes()
        for p in sorted(top.rglob("*"))
        if p.is_file() and not p.is_symlink()
    }


def test_linked_raw_inputs_are_archived_by_content(tmp_path: Path) -> None:
    f = _folders(tmp_path)
    (f.wd / "raw" / "real.mcap").write_bytes(b"real log bytes")
    (f.wd / "raw" / "link.mcap").symlink_to("real.mcap")  # a link inside the campaign
    (f.wd / "raw" / "ext.mcap").symlink_to(f.outside / "far.mcap")  # named by the config
    (f.wd / "results" / "a" / "alias.csv").symlink_to("track.csv")  # a result link inside
    out = _build(f, _config(a="raw/link.mcap", b="raw/ext.mcap"))
    got = _extract(out, tmp_path / "unpacked")
    # each raw input is at the path the config names, with the bytes the link pointed to
    assert got["raw/link.mcap"] == b"real log bytes"
    assert got["raw/ext.mcap"] == b"far log bytes"
    assert got["results/a/alias.csv"] == got["results/a/track.csv"] == b"t,x\n0,1\n"
    manifest = json.loads(got[MANIFEST])
    for run, name in (("a", "raw/link.mcap"), ("b", "raw/ext.mcap")):
        entry = manifest["raw_inputs"][run]["log"]
        assert entry["archived_as"] == name
        assert entry["sha256"] == sha256(got[name]) and entry["size"] == len(got[name])
        assert entry["blake3"] == blake3.blake3(got[name]).hexdigest()
    # every file the manifest lists is in the archive with that size and hash, and no other
    listed = {e["path"]: e for e in manifest["files"]}
    assert set(listed) == set(got) - {MANIFEST}
    for name, e in listed.items():
        assert (e["size"], e["sha256"]) == (len(got[name]), sha256(got[name])), name
    assert "secret" not in b"".join(got.values()).decode(errors="replace")


@pytest.mark.parametrize(
    "where", ["results/a/leak.txt", "reports/leak.txt", "code:pipeline/leak.py"]
)
def test_link_to_outside_is_refused_naming_it(tmp_path: Path, where: str) -> None:
    f = _folders(tmp_path)
    (f.wd / "raw" / "r.mcap").write_bytes(b"log")
    link = f.code / where[5:] if where.startswith("code:") else f.wd / where
    link.symlink_to(f.outside / "secret.txt")
    with pytest.raises(ValueError, match="outside the campaign and code folders") as err:
        _build(f, _config(a="raw/r.mcap"))
    assert str(link) in str(err.value)
    assert not (f.wd / "reports" / "campaign.tar.gz").exists()


@pytest.mark.parametrize(
    "where", ["results/a/linked_dir", "reports/linked_dir", "code:pipeline/linked_dir", "raw"]
)
def test_link_to_a_directory_is_refused_naming_it(tmp_path: Path, where: str) -> None:
    # before: [Errno 21] Is a directory for the code folder, silently skipped under results/
    f = _folders(tmp_path)
    (f.wd / "raw" / "r.mcap").write_bytes(b"log")
    if where == "raw":  # a raw input that is a link to a directory
        link = f.wd / "raw" / "r_dir.mcap"
        config = _config(a="raw/r_dir.mcap")
    else:
        link = f.code / where[5:] if where.startswith("code:") else f.wd / where
        config = _config(a="raw/r.mcap")
    link.symlink_to(f.outside / "dir", target_is_directory=True)
    with pytest.raises(ValueError, match="link to a directory") as err:
        _build(f, config)
    assert str(link) in str(err.value)
