"""Run the default campaign on two versions of the code and compare its outputs byte for byte.

Usage::

    python benchmarks/check_byte_identical.py main arch           # two git refs of this repo
    python benchmarks/check_byte_identical.py /path/a /path/b     # two working trees
    python benchmarks/check_byte_identical.py main .  --keep /tmp/bytes   # keep both copies
    python benchmarks/check_byte_identical.py main . --keep /tmp/bytes --reuse-a  # A built before

Each side is copied to the *same* temporary folder in turn (a git ref with ``git archive``, a
working tree with its tracked and untracked-but-not-ignored files), ``snakemake --cores 2`` runs
there with ``PYTHONPATH`` on the copy (so the copy's ``pipeline`` package runs, not an installed
one), and the copy's ``results/`` and ``reports/`` are moved aside. Building both in one folder
means absolute paths written into an output are the same on both sides without any rewriting.

What is compared, and what is not (the honest part):

- Every file under ``results/`` and ``reports/`` is compared byte for byte, except
  ``results/benchmarks/*.tsv`` (Snakemake's per-job wall time and memory: measurements of the
  machine, different on every run of the same code) and ``results/logs/`` (each stage's stderr:
  progress lines carry wall-clock timings). Both are listed when present on one side only.
- The code version that outputs legitimately record: in the default campaign it is only the
  package version string ``motonav <__version__>`` (``pipeline/__init__.py``), written into the
  simulated MCAP logs' header (``library``), the Foxglove export's header, the simulated runs'
  metadata and the campaign HTML page. No git commit is recorded by the default target (only the
  ``archive`` rule records the commit, and it is not part of ``all``). A refactor that does not
  bump ``__version__`` therefore must produce identical bytes *with no normalisation at all*; the
  script checks that both sides declare the same ``__version__`` and refuses to compare otherwise.

Exit status 0 when every compared file is identical, 1 otherwise (the differing files printed).
"""

from __future__ import annotations

import argparse
import ast
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
OUTPUT_DIRS = ("results", "reports")
#: Not compared: machine measurements (Snakemake benchmark TSVs) and stderr logs with timings.
SKIPPED = ("results/benchmarks/", "results/logs/")


def copy_source(src: str, dest: Path) -> None:
    """A clean copy of ``src`` (a worktree folder or a git ref of this repo) into ``dest``."""
    dest.mkdir(parents=True)
    if Path(src).is_dir():
        files = subprocess.run(
            ["git", "-C", src, "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
            capture_output=True,
            check=True,
        ).stdout.split(b"\0")
        for rel in filter(None, files):
            p = Path(src) / os.fsdecode(rel)
            if p.is_file():
                (dest / os.fsdecode(rel)).parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(p, dest / os.fsdecode(rel))
        return
    archive = subprocess.run(
        ["git", "-C", str(REPO), "archive", "--format=tar", src], capture_output=True, check=True
    ).stdout
    subprocess.run(["tar", "-x", "-C", str(dest)], input=archive, check=True)


def motonav_bin(bindir: Path) -> Path:
    """``bindir`` holding a ``motonav`` that runs the ``pipeline`` on ``PYTHONPATH``, through
    its entry point whichever it is: the installed script calls the installed version's
    (``console_main``), which an older commit's copy lacks (it had ``main``)."""
    bindir.mkdir(parents=True, exist_ok=True)
    wrapper = bindir / "motonav"
    wrapper.write_text(
        f"#!{sys.executable}\nimport sys\nimport pipeline.cli as c\n"
        "sys.exit(getattr(c, 'console_main', c.main)())\n"
    )
    wrapper.chmod(0o755)
    return bindir


def _version(tree: Path) -> str:
    """``__version__`` of the copy's package, read without importing it."""
    for node in ast.parse((tree / "pipeline" / "__init__.py").read_text()).body:
        if isinstance(node, ast.Assign) and getattr(node.targets[0], "id", "") == "__version__":
            return ast.literal_eval(node.value)
    raise SystemExit(f"{tree}: no __version__ in pipeline/__init__.py")


def build(src: str, work: Path, out: Path, cores: int) -> str:
    """Run the default campaign of ``src`` in ``work`` and move its outputs to ``out``."""
    if work.exists():
        shutil.rmtree(work)
    copy_source(src, work)
    env = {
        **os.environ,
        "PYTHONPATH": str(work),
        "PATH": os.pathsep.join([str(motonav_bin(out.with_suffix(".bin"))), os.environ["PATH"]]),
    }
    print(f"[{src}] snakemake --cores {cores} in {work}", file=sys.stderr, flush=True)
    log = out.with_suffix(".snakemake.log")
    with log.open("wb") as f:
        res = subprocess.run(
            ["snakemake", "--cores", str(cores)], cwd=work, env=env, stdout=f, stderr=f, check=False
        )
    if res.returncode != 0:
        raise SystemExit(f"[{src}] snakemake failed ({res.returncode}); see {log}")
    out.mkdir(parents=True)
    (out / "VERSION").write_text(_version(work))
    for d in OUTPUT_DIRS:
        shutil.move(work / d, out / d)
    return _version(work)


def _files(root: Path) -> dict[str, Path]:
    """Every output file under ``root``'s results/ and reports/, by relative path."""
    out = {}
    for d in OUTPUT_DIRS:
        for p in sorted((root / d).rglob("*")):
            if p.is_file():
                out[p.relative_to(root).as_posix()] = p
    return out


def _same(a: Path, b: Path) -> bool:
    """Byte-for-byte equality, in 1 MB blocks."""
    if a.stat().st_size != b.stat().st_size:
        return False
    with a.open("rb") as fa, b.open("rb") as fb:
        while True:
            ca, cb = fa.read(1 << 20), fb.read(1 << 20)
            if ca != cb:
                return False
            if not ca:
                return True


def compare(a: Path, b: Path) -> tuple[list[str], list[str], int]:
    """(differing or one-sided files, skipped files, number compared)."""
    fa, fb = _files(a), _files(b)
    differ, skipped, n = [], [], 0
    for rel in sorted(set(fa) | set(fb)):
        if rel.startswith(SKIPPED):
            skipped.append(rel)
            continue
        if rel not in fa or rel not in fb:
            differ.append(f"{rel} (only in {'B' if rel not in fa else 'A'})")
            continue
        n += 1
        if not _same(fa[rel], fb[rel]):
            differ.append(rel)
    return differ, skipped, n


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("a", help="git ref or working-tree folder (the baseline)")
    p.add_argument("b", help="git ref or working-tree folder (the candidate)")
    p.add_argument("--cores", type=int, default=2)
    p.add_argument("--keep", type=Path, help="folder to keep both builds in (default: temporary)")
    p.add_argument(
        "--reuse-a",
        action="store_true",
        help="take A's outputs from an earlier run with the same --keep (KEEP/A) instead of building",
    )
    args = p.parse_args(argv)
    tmp = Path(tempfile.mkdtemp(prefix="motonav-bytes-")) if args.keep is None else args.keep
    tmp.mkdir(parents=True, exist_ok=True)
    try:
        work = tmp / "work"
        if args.reuse_a and (tmp / "A" / "VERSION").is_file():
            va = (tmp / "A" / "VERSION").read_text()
            print(f"[{args.a}] outputs reused from {tmp / 'A'}", file=sys.stderr)
        else:
            shutil.rmtree(tmp / "A", ignore_errors=True)
            va = build(args.a, work, tmp / "A", args.cores)
        shutil.rmtree(tmp / "B", ignore_errors=True)
        vb = build(args.b, work, tmp / "B", args.cores)
        if va != vb:
            print(f"__version__ differs ({va} vs {vb}): outputs record it; not compared")
            return 1
        differ, skipped, n = compare(tmp / "A", tmp / "B")
        print(f"compared {n} files under {', '.join(OUTPUT_DIRS)}/ (version {va} on both sides)")
        print(f"skipped {len(skipped)} timing files ({', '.join(SKIPPED)})")
        for rel in differ:
            print(f"DIFFERS: {rel}")
        print("byte-identical" if not differ else f"{len(differ)} files differ")
        return 0 if not differ else 1
    finally:
        if args.keep is None:
            shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
