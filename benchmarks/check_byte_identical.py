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

- The λ study's case files (``results/lambda_study/*.json``, intermediate: rule
  ``lambda_study`` gathers them) are named by job, and a job runs ``lambda_study.cases_per_job``
  cases: when that grouping differs between the sides, the file names differ though the cases
  do not. Those files are then compared as the case records they hold (parsed: the JSON floats
  are repr()'s round trip, so equal records are equal doubles), every case on both sides, and
  reported as regrouped, not as differing; every other file is still compared byte for byte.

Each side's ``snakemake`` wall time is printed: both are cold (a fresh copy, so numba compiles
every kernel on first use, as on a fresh clone) and measured in the same invocation.

Exit status 0 when every compared file is identical, 1 otherwise (the differing files printed).
"""

from __future__ import annotations

import argparse
import ast
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
OUTPUT_DIRS = ("results", "reports")
#: Not compared: machine measurements (Snakemake benchmark TSVs) and stderr logs with timings.
SKIPPED = ("results/benchmarks/", "results/logs/")
#: The λ study's case files: named by job (lambda_study.cases_per_job), compared as records.
LAMBDA_CASES = "results/lambda_study/"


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
    t0 = time.perf_counter()
    with log.open("wb") as f:
        res = subprocess.run(
            ["snakemake", "--cores", str(cores)], cwd=work, env=env, stdout=f, stderr=f, check=False
        )
    wall = time.perf_counter() - t0
    print(f"[{src}] campaign: {wall:.1f} s wall (cold copy)", flush=True)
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


def _case_records(files: dict[str, Path]) -> dict[str, object]:
    """The λ study's case records of the case files among ``files``, by case."""
    out: dict[str, object] = {}
    for rel, p in files.items():
        if rel.startswith(LAMBDA_CASES) and rel.endswith(".json"):
            for rec in json.loads(p.read_text())["cases"]:
                out[rec["case"]] = rec
    return out


def compare(a: Path, b: Path) -> tuple[list[str], list[str], int]:
    """(differing or one-sided files, skipped files, number compared)."""
    fa, fb = _files(a), _files(b)
    differ, skipped, n = [], [], 0
    cases_a = {r for r in fa if r.startswith(LAMBDA_CASES)}
    cases_b = {r for r in fb if r.startswith(LAMBDA_CASES)}
    regrouped = cases_a != cases_b
    if regrouped:
        ra, rb = _case_records(fa), _case_records(fb)
        if ra == rb:
            print(
                f"{LAMBDA_CASES}: regrouped ({len(cases_a)} files in A, {len(cases_b)} in B), "
                f"the same {len(ra)} case records"
            )
        else:
            bad = sorted(k for k in set(ra) | set(rb) if ra.get(k) != rb.get(k))
            differ.append(f"{LAMBDA_CASES} case records differ: {', '.join(bad)}")
    for rel in sorted(set(fa) | set(fb)):
        if rel.startswith(SKIPPED):
            skipped.append(rel)
            continue
        if regrouped and rel.startswith(LAMBDA_CASES):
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
