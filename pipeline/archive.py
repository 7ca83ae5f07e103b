"""One byte-reproducible archive of a campaign: code, config, raw inputs, results, report, manifest.

``motonav archive`` (Snakemake target ``archive``) writes a ``.tar.gz`` that unpacks into one
folder, ``<campaign name>/``, laid out as a workflow folder that runs as it is::

    Snakefile, pipeline/, config/, ...   the code: every file git tracks, plus untracked files that
                                         .gitignore does not exclude, as they are on disk (the code
                                         that ran); without git, the code folder less caches/outputs
    raw/...                              every raw input of the config (simulated or given), at the
                                         path the config names (inputs outside the campaign folder:
                                         raw/external/<sha256[:16]>/<name>)
    results/...                          everything under results/ except results/logs/ and
                                         results/benchmarks/ (timings, host noise: not reproducible)
    reports/...                          the report: index.html and every figure (no archives)
    campaign/config.json                 the validated config that ran (schema defaults filled in)
    campaign/configfiles/...             the YAML files it came from, as given
    campaign/git-diff-HEAD.patch         only for a dirty work tree: ``git diff --binary HEAD``
    MANIFEST.json                        commit, dirty state, package versions, the sha256 and
                                         blake3 of each raw input (blake3 is what the tables'
                                         provenance names), and every file above with its size
                                         and sha256

The archive is a function of those files alone: names sorted, mtime fixed (``SOURCE_DATE_EPOCH``,
else the commit time, else 0), uid/gid 0, no user or group names, mode 0644 or 0755, gzip with no
name and mtime 0. The same campaign gives the same bytes. The manifest says how to re-run it.

Only the standard library is imported at module level, so the CLI builds its parser cheaply.
"""

from __future__ import annotations

import argparse
import copy
import gzip
import hashlib
import io
import json
import os
import platform
import re
import stat
import subprocess
import sys
import tarfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pipeline.io.digest import SOURCE_HASH, sha256_file, source_hash_file

FORMAT = "motonav-campaign-archive/1"
META_DIR = "campaign"
MANIFEST = "MANIFEST.json"
#: results/ subfolders left out: per-job stderr logs and Snakemake benchmark timings (wall time,
#: memory, load) differ on every run, so they would break byte-reproducibility of the archive.
EXCLUDED_RESULTS = ("logs", "benchmarks")
#: packages whose versions the manifest names first (every installed distribution follows).
PACKAGES = (
    "motonav",
    "numpy",
    "scipy",
    "pyarrow",
    "mcap",
    "mcap-ros2-support",
    "snakemake",
    "matplotlib",
    "pyyaml",
    "jsonschema",
)
#: without git, these folders of the code folder are not code.
NON_CODE_DIRS = {
    ".git",
    ".snakemake",
    ".pytest_cache",
    ".ruff_cache",
    ".hypothesis",
    ".benchmarks",
    "__pycache__",
    "build",
    "dist",
    "results",
    "reports",
    "raw",
    META_DIR,
}


@dataclass(frozen=True)
class Entry:
    """One archive member: its name inside the prefix, where its bytes come from, and its kind."""

    arcname: str
    kind: str  # code | config | raw | result | report | meta
    source: Path | None = None
    data: bytes | None = None

    def size(self) -> int:
        return len(self.data) if self.data is not None else self.source.stat().st_size

    def executable(self) -> bool:
        return self.source is not None and bool(self.source.stat().st_mode & stat.S_IXUSR)

    def sha256(self) -> str:
        if self.data is not None:
            return hashlib.sha256(self.data).hexdigest()
        return sha256_file(self.source)


def _git(code_dir: Path, *args: str) -> str | None:
    try:
        res = subprocess.run(["git", "-C", str(code_dir), *args], capture_output=True, check=False)
    except OSError:
        return None
    return res.stdout.decode("utf-8", "surrogateescape") if res.returncode == 0 else None


def git_info(code_dir: Path) -> dict[str, Any] | None:
    """Commit, commit time and dirty state of the code folder, or None outside a git work tree."""
    if (_git(code_dir, "rev-parse", "--is-inside-work-tree") or "").strip() != "true":
        return None
    commit = (_git(code_dir, "rev-parse", "--verify", "-q", "HEAD") or "").strip() or None
    ctime = _git(code_dir, "log", "-1", "--format=%ct") if commit else None
    status = _git(code_dir, "status", "--porcelain=v1", "-z", "--untracked-files=all", "--", ".")
    modified, untracked = [], []
    items = iter((status or "").split("\0"))
    for item in items:
        if not item:
            continue
        code, name = item[:2], item[3:]
        (untracked if code == "??" else modified).append(name)
        if "R" in code or "C" in code:
            next(items, None)  # -z puts a rename's or copy's source path in the next field
    return {
        "commit": commit,
        "commit_time": int(ctime) if ctime and ctime.strip() else None,
        "dirty": bool(modified or untracked),
        "modified": sorted(modified),  # staged or unstaged changes to tracked files (repo paths)
        "untracked": sorted(untracked),  # archived as code all the same
    }


def code_files(code_dir: Path, use_git: bool) -> list[str]:
    """The code folder's files (relative, sorted): git's tracked + unignored files, else a walk."""
    if use_git:
        out = _git(code_dir, "ls-files", "-z", "--cached", "--others", "--exclude-standard")
        names = {n for n in (out or "").split("\0") if n}
        return sorted(n for n in names if (code_dir / n).is_file() or (code_dir / n).is_symlink())
    files = []
    for root, dirs, fnames in os.walk(code_dir):
        dirs[:] = sorted(d for d in dirs if d not in NON_CODE_DIRS and not d.endswith(".egg-info"))
        _refuse_linked_dirs(Path(root), dirs)
        for f in fnames:
            rel = (Path(root) / f).relative_to(code_dir).as_posix()
            if rel == MANIFEST or f.endswith((".pyc", ".tar.gz", ".tgz")):
                continue
            files.append(rel)
    return sorted(files)


def environment() -> dict[str, Any]:
    """Python, platform and package versions (the named ones, then every installed distribution)."""
    from importlib import metadata

    def version(name: str) -> str | None:
        try:
            return metadata.version(name)
        except metadata.PackageNotFoundError:
            return None

    dists = {}
    for d in metadata.distributions():
        name = d.metadata["Name"]
        if name:
            dists.setdefault(re.sub(r"[-_.]+", "-", name).lower(), d.version)
    return {
        "python": platform.python_version(),
        "python_implementation": platform.python_implementation(),
        "python_build": " ".join(platform.python_build()),
        "platform": platform.platform(),
        "machine": platform.machine(),
        "packages": {p: version(p) for p in PACKAGES},
        "distributions": dict(sorted(dists.items())),
    }


def raw_inputs(config: dict[str, Any]) -> dict[str, dict[str, str]]:
    """Every raw file each run reads, by role (``log``, ``companion``...), as the ingest rule does."""
    from pipeline.runs import run_inputs

    return {run: run_inputs(config, run) for run in config["runs"]}


def _inside(path: Path, folder: Path) -> str | None:
    try:
        return path.resolve().relative_to(folder.resolve()).as_posix()
    except ValueError:
        return None


def _lexically_inside(path: Path, folder: Path) -> str | None:
    """``path`` relative to ``folder`` by name alone (links not followed), or None if outside.

    The archive keeps a raw input at the path the config names, even where that path is a
    link to elsewhere: the unpacked config must find it there.
    """
    rel = os.path.relpath(os.path.abspath(path), os.path.abspath(folder))
    return None if rel == ".." or rel.startswith("../") else Path(rel).as_posix()


def _content(path: Path, roots: list[Path] | None, what: str) -> Path:
    """The regular file whose bytes are archived for ``path`` (which may be a symbolic link).

    The archive holds no links: a link member unpacks to nothing useful on another machine (its
    target is not in the archive, or not at that path), while MANIFEST.json would list the
    target's size and hash. So a link to a file is archived as that file's content — if it
    points inside ``roots`` (the campaign and code folders; None: anywhere, for files the config
    names itself). A link to a directory, a broken link or one to outside ``roots`` is refused,
    naming the path: archiving it would silently leave data out.
    """
    if not path.is_symlink():
        if path.is_dir():
            raise ValueError(f"{what} {path}: a directory where a file was expected")
        return path
    target = path.resolve()
    if not target.exists():
        raise ValueError(f"{what} {path}: broken symbolic link (to {os.readlink(path)})")
    if target.is_dir():
        raise ValueError(
            f"{what} {path}: symbolic link to a directory ({target}); the archive holds no "
            "links: replace it by the files themselves"
        )
    if roots is not None and not any(_inside(target, r) is not None for r in roots):
        raise ValueError(
            f"{what} {path}: symbolic link to {target}, outside the campaign and code folders; "
            "copy the file in (raw inputs may lie anywhere: name them in the config)"
        )
    return target


def _refuse_linked_dirs(root: Path, dirs: list[str]) -> None:
    """os.walk does not descend into linked directories: their files would be left out without
    a word, so they are refused like links to directories elsewhere."""
    for d in dirs:
        if (root / d).is_symlink():
            raise ValueError(
                f"{root / d}: symbolic link to a directory ({(root / d).resolve()}); the "
                "archive holds no links: replace it by the files themselves"
            )


def _walk(folder: Path) -> list[Path]:
    out = []
    for root, dirs, fnames in os.walk(folder):
        _refuse_linked_dirs(Path(root), dirs)
        dirs.sort()
        out.extend(Path(root) / f for f in fnames)
    return sorted(out)


def _safe(arcname: str) -> str:
    parts = Path(arcname).parts
    if not parts or Path(arcname).is_absolute() or ".." in parts:
        raise ValueError(f"refusing to archive a path outside the campaign folder: {arcname}")
    return Path(arcname).as_posix()


def _load_configfiles(configfiles: list[Path], schema: Path) -> dict[str, Any]:
    """Merge YAML/JSON config files as Snakemake does and validate them (filling defaults)."""
    import yaml
    from snakemake.utils import update_config, validate

    cfg: dict[str, Any] = {}
    for f in configfiles:
        update_config(cfg, yaml.safe_load(f.read_text()) or {})
    validate(cfg, str(schema))
    return copy.deepcopy(cfg)


class _Members:
    """The archive's members by archive name; one name may be added twice only for one file."""

    def __init__(self) -> None:
        self.entries: dict[str, Entry] = {}

    def add(self, e: Entry) -> None:
        name = _safe(e.arcname)
        old = self.entries.get(name)
        if old is not None:
            same = (
                old.source is not None
                and e.source is not None
                and old.source.resolve() == e.source.resolve()
            )
            if not same and old.sha256() != e.sha256():
                raise ValueError(f"two different files would be archived as {name}")
            return
        self.entries[name] = e


def collect(
    config: dict[str, Any],
    workdir: Path,
    code_dir: Path,
    out: Path,
    configfiles: list[Path] = (),
) -> tuple[list[Entry], dict[str, Any]]:
    """The archive's members and the manifest's header (everything but the file list).

    In order: the code, the raw inputs (with the config relocated where one lies outside the
    campaign folder), the results and reports, the config (and a diff of uncommitted code),
    then a note if code changed after the results were written."""
    git = git_info(code_dir)
    members = _Members()
    notes: list[str] = []
    roots = [workdir, code_dir]
    for rel in code_files(code_dir, git is not None):
        members.add(Entry(rel, "code", source=_content(code_dir / rel, roots, "code file")))
    raws, relocated = _add_raw_inputs(members, config, workdir, notes)
    _add_outputs(members, workdir, out, roots)
    cfiles = _add_config(members, config, relocated, configfiles, workdir, code_dir, git)
    _note_stale_code(members.entries, notes)
    entries = members.entries
    if "SOURCE_DATE_EPOCH" in os.environ:
        mtime = int(os.environ["SOURCE_DATE_EPOCH"])
    else:
        mtime = (git or {}).get("commit_time") or 0
    from pipeline import __version__

    header = {
        "format": FORMAT,
        "campaign": config["campaign"]["name"],
        "created_by": f"motonav {__version__}",
        "mtime": mtime,
        "code": {
            "git": git,
            "source": "tracked and unignored untracked files of the work tree, as on disk"
            if git
            else "the code folder's files, less caches and outputs (no git)",
            "files": sum(e.kind == "code" for e in entries.values()),
        },
        "config": {
            "validated": f"{META_DIR}/config.json",
            "relocated": f"{META_DIR}/config-relocated.json" if relocated != config else None,
            "configfiles": cfiles,
        },
        "raw_inputs": raws,
        "environment": environment(),
        "excluded": {
            **{
                f"results/{d}/": "per-job logs and benchmark timings: not reproducible"
                for d in EXCLUDED_RESULTS
            },
            "reports/*.tar.gz": "archives (this one and earlier ones)",
            ".snakemake/": "Snakemake's own metadata",
        },
        "notes": notes,
        "rerun": (
            "rm -rf results reports && PYTHONPATH=$PWD python -m snakemake --cores 2 "
            f"--configfile {META_DIR}/"
            + ("config-relocated.json" if relocated != config else "config.json")
            + "  (the installed motonav command must import this folder's pipeline package:"
            " PYTHONPATH does that for an editable or no install; else pip install -e . in a"
            " fresh venv with the versions under environment)"
        ),
    }
    return [entries[k] for k in sorted(entries)], header


def _add_raw_inputs(
    members: _Members, config: dict[str, Any], workdir: Path, notes: list[str]
) -> tuple[dict[str, dict[str, dict[str, Any]]], dict[str, Any]]:
    """Every run's raw inputs, archived by content; a file outside the campaign folder goes
    under ``raw/external/`` and the relocated config points there."""
    raws: dict[str, dict[str, dict[str, Any]]] = {}
    relocated = copy.deepcopy(config)
    for run, roles in raw_inputs(config).items():
        raws[run] = {}
        for role, given in roles.items():
            src = Path(given) if Path(given).is_absolute() else workdir / given
            what = f"raw input of run {run} ({role})"
            if src.is_symlink() or src.is_dir():
                # named by the config, so allowed to point anywhere; archived by content
                src_content = _content(src, None, what)
            elif not src.is_file():
                raise FileNotFoundError(f"{what} not found: {given}")
            else:
                src_content = src
            sha = sha256_file(src_content)
            inside = _lexically_inside(src, workdir)
            if inside is None and (parent := _inside(src.parent, workdir)) is not None:
                # the campaign folder reached by another spelling (a link to it, say)
                inside = src.name if parent == "." else f"{parent}/{src.name}"
            arc = inside if inside is not None else f"raw/external/{sha[:16]}/{src.name}"
            if inside is None:
                notes.append(f"run {run}: {role} input {given} lies outside the campaign folder")
                key = {"log": "input", "companion": "companion_log"}.get(role)
                if key and key in relocated["runs"][run]:
                    relocated["runs"][run][key] = arc
            members.add(Entry(arc, "raw", source=src_content))
            raws[run][role] = {
                "path": given,
                "archived_as": arc,
                "sha256": sha,
                SOURCE_HASH: source_hash_file(src_content),
                "size": src_content.stat().st_size,
                "produced_by": "rule simulate" if "simulate" in config["runs"][run] else "config",
            }

    return raws, relocated


def _add_outputs(members: _Members, workdir: Path, out: Path, roots: list[Path]) -> None:
    """``results/`` (less per-job logs and timings) and ``reports/`` (less archives)."""
    out_r = out.resolve()
    part = out_r.with_name(out_r.name + ".part")
    for f in _walk(workdir / "results"):
        rel = f.relative_to(workdir).as_posix()
        if rel.split("/")[1] in EXCLUDED_RESULTS or f.resolve() in (out_r, part):
            continue
        members.add(Entry(rel, "result", source=_content(f, roots, "result")))
    for f in _walk(workdir / "reports"):
        rel = f.relative_to(workdir).as_posix()
        if f.resolve() in (out_r, part) or f.name.endswith((".tar.gz", ".tgz", ".part")):
            continue  # the archive itself, or an earlier one
        members.add(Entry(rel, "report", source=_content(f, roots, "report file")))


def _dump(obj: Any) -> bytes:
    return (json.dumps(obj, indent=2, ensure_ascii=False) + "\n").encode()


def _add_config(
    members: _Members,
    config: dict[str, Any],
    relocated: dict[str, Any],
    configfiles: list[Path],
    workdir: Path,
    code_dir: Path,
    git: dict[str, Any] | None,
) -> list[dict[str, str]]:
    """The validated (and relocated) config, the config files as given, and a diff of code
    not committed; returns the config files' manifest entries."""
    # key order kept: the order of runs is the order of the report's rows and figures.
    members.add(Entry(f"{META_DIR}/config.json", "config", data=_dump(config)))
    if relocated != config:
        members.add(Entry(f"{META_DIR}/config-relocated.json", "config", data=_dump(relocated)))
    cfiles = []
    for f in configfiles:
        src = f if f.is_absolute() else workdir / f
        rel = _inside(src, workdir) or f"external/{sha256_file(src)[:16]}/{src.name}"
        arc = f"{META_DIR}/configfiles/{rel}"
        members.add(Entry(arc, "config", source=_content(src, None, "config file")))
        # as given, but relative to the campaign folder when inside it: the manifest (and so the
        # archive's bytes) must not depend on where the campaign folder lies
        cfiles.append({"given": _inside(src, workdir) or str(f), "archived_as": arc})
    if git and git["modified"]:
        diff = subprocess.run(
            ["git", "-C", str(code_dir), "diff", "--binary", "HEAD", "--", "."],
            capture_output=True,
            check=True,
        ).stdout
        members.add(Entry(f"{META_DIR}/git-diff-HEAD.patch", "meta", data=diff))
    return cfiles


def _note_stale_code(entries: dict[str, Entry], notes: list[str]) -> None:
    # Snakemake reruns a job when its rule changes, not when the package it calls does: code
    # edited after the results were written may not be the code that wrote them.
    made = [e.source.stat().st_mtime for e in entries.values() if e.kind in ("result", "report")]
    newer = [
        e.arcname
        for e in entries.values()
        if e.kind == "code"
        and made
        and (e.arcname.endswith(".py") or e.arcname in ("Snakefile", "config/schema.yaml"))
        and not e.arcname.startswith(("tests/", "benchmarks/"))
        and e.source.stat().st_mtime > min(made)
    ]
    if newer:
        notes.append(
            "code changed after the oldest result was written (results may not come from the "
            "archived code; rerun from scratch to be sure): " + ", ".join(sorted(newer))
        )
        print(f"motonav archive: warning: {notes[-1]}", file=sys.stderr)


class _HashingReader(io.RawIOBase):
    """File reader that hashes what tarfile copies, to catch a file changing while archived."""

    def __init__(self, f: Any) -> None:
        self.f, self.h = f, hashlib.sha256()

    def readable(self) -> bool:
        return True

    def read(self, n: int = -1) -> bytes:
        b = self.f.read(n)
        self.h.update(b)
        return b


def write_archive(entries: list[Entry], header: dict[str, Any], out: Path, prefix: str) -> dict:
    """Write ``out`` (atomically) with MANIFEST.json; returns the manifest."""
    files = []
    sums: dict[str, str] = {}
    for e in entries:
        sums[e.arcname] = e.sha256()
        files.append(
            {"path": e.arcname, "kind": e.kind, "size": e.size(), "sha256": sums[e.arcname]}
        )
    manifest = {**header, "files": files}
    mdata = (json.dumps(manifest, indent=2, ensure_ascii=False) + "\n").encode()
    members = sorted([*entries, Entry(MANIFEST, "meta", data=mdata)], key=lambda e: e.arcname)
    mtime = int(header["mtime"])

    out.parent.mkdir(parents=True, exist_ok=True)
    part = out.with_name(out.name + ".part")
    try:
        with (
            open(part, "wb") as raw,
            gzip.GzipFile(filename="", mode="wb", fileobj=raw, compresslevel=6, mtime=0) as gz,
            tarfile.open(fileobj=gz, mode="w", format=tarfile.PAX_FORMAT) as tar,
        ):
            for e in members:
                ti = tarfile.TarInfo(f"{prefix}/{e.arcname}")
                ti.mtime, ti.uid, ti.gid, ti.uname, ti.gname = mtime, 0, 0, "", ""
                if e.source is not None and e.source.is_symlink():  # collect() resolves links
                    raise ValueError(f"{e.source}: a symbolic link would be archived as such")
                ti.mode = 0o755 if e.executable() else 0o644
                if e.data is not None:
                    ti.size = len(e.data)
                    tar.addfile(ti, io.BytesIO(e.data))
                    continue
                ti.size = e.size()
                with open(e.source, "rb") as f:
                    r = _HashingReader(f)
                    tar.addfile(ti, r)
                if e.arcname in sums and r.h.hexdigest() != sums[e.arcname]:
                    raise OSError(f"{e.source} changed while it was archived")
        os.replace(part, out)
    finally:
        if part.exists():
            part.unlink()
    return manifest


def build(
    out: str | Path,
    *,
    config: dict[str, Any] | None = None,
    configfiles: list[str | Path] = (),
    workdir: str | Path = ".",
    code_dir: str | Path | None = None,
    prefix: str | None = None,
) -> dict[str, Any]:
    """Archive the campaign in ``workdir`` run by the code in ``code_dir``; returns the manifest."""
    wd = Path(workdir)
    code = Path(code_dir) if code_dir else Path(__file__).resolve().parents[1]
    if not (code / "Snakefile").is_file():
        raise FileNotFoundError(f"no Snakefile in the code folder {code}")
    cfiles = [Path(f) for f in configfiles]
    if config is None:
        cfiles = cfiles or [Path("config/config.yaml")]
        config = _load_configfiles(
            [f if f.is_absolute() else wd / f for f in cfiles], code / "config" / "schema.yaml"
        )
    if not (wd / "reports" / "index.html").is_file():
        raise FileNotFoundError(f"no campaign report {wd / 'reports' / 'index.html'}: run it first")
    name = prefix or re.sub(r"[^A-Za-z0-9._-]+", "-", config["campaign"]["name"]).strip(".-")
    dest = Path(out) if Path(out).is_absolute() else wd / out
    entries, header = collect(config, wd, code, dest, cfiles)
    return write_archive(entries, header, dest, name or "campaign")


def add_arguments(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    p.add_argument("--out", required=True, help="the archive to write (.tar.gz)")
    p.add_argument(
        "--config-json",
        help="the validated config that ran, as JSON (what the Snakefile passes); "
        "else --configfile files are validated here",
    )
    p.add_argument(
        "--configfile",
        action="append",
        default=[],
        help="a config file of the campaign (repeatable; archived as given)",
    )
    p.add_argument("--workdir", default=".", help="the campaign folder (results/, reports/, raw/)")
    p.add_argument(
        "--code-dir",
        help="the workflow's code folder (with the Snakefile); default: this package's",
    )
    p.add_argument("--prefix", help="top folder inside the archive; default: the campaign name")
    return p


def run(args: argparse.Namespace) -> int:
    manifest = build(
        args.out,
        config=json.loads(args.config_json) if args.config_json else None,
        configfiles=args.configfile,
        workdir=args.workdir,
        code_dir=args.code_dir,
        prefix=args.prefix,
    )
    git = manifest["code"]["git"] or {}
    print(
        f"motonav archive: {args.out}: {len(manifest['files']) + 1} files; commit "
        f"{git.get('commit') or 'none'}{' (dirty work tree)' if git.get('dirty') else ''}",
        file=sys.stderr,
    )
    return 0


def main(argv: list[str] | None = None) -> int:
    p = add_arguments(argparse.ArgumentParser(prog="motonav archive", description=__doc__))
    args = p.parse_args(argv)
    try:
        return run(args)
    except (ValueError, OSError) as e:
        print(f"motonav archive: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
