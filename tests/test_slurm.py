"""The workflow on a real one-node SLURM cluster: same bytes as a local run of the same campaign.

The cluster (munged, slurmctld, slurmd on localhost, no slurmdbd) is brought up by
``.ci/install-slurm.sh start`` and stopped by ``.ci/install-slurm.sh stop`` in the fixture's
teardown, unless it was already running before the test (then it is left as it was). Jobs are
submitted through the repository's SLURM profile (``config/profiles/slurm``), whose status source
is squeue. Skipped, with the reason, where the plugin or the SLURM packages are missing
(``pip install -e '.[slurm]'``; ``bash .ci/install-slurm.sh install``) or where we are not root.
"""

from __future__ import annotations

import importlib.util
import os
import re
import shutil
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import pytest
import yaml
from _campaigns import SHARED_TINY, shared_campaign

ROOT = Path(__file__).resolve().parents[1]
SNAKEFILE = str(ROOT / "Snakefile")
SCRIPT = ROOT / ".ci" / "install-slurm.sh"
PROFILE_LOCAL = ROOT / "config" / "profiles" / "local"
PROFILE_SLURM = ROOT / "config" / "profiles" / "slurm"

pytestmark = [pytest.mark.e2e, pytest.mark.slow]

# The session's shared campaign (two simulated half laps, tests/_campaigns.py): what is compared
# is where the jobs ran and that the bytes are the local run's, not what a longer run scores. Its
# local run is the one the archive and browser tests read, built once per session (#28).
TINY = SHARED_TINY

SUBMITTED = re.compile(r"Job (\S+) has been submitted with SLURM jobid (\d+) \(log: (.+?)\)\.")
RUN_ID = re.compile(r"SLURM run ID: (\S+)")


def _env() -> dict[str, str]:
    """The submitting shell's environment, with this interpreter's bin (and `motonav`) on PATH.

    sbatch --export=ALL (the plugin's default) hands exactly this environment to every job.
    """
    env = dict(os.environ)
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    for k in [k for k in env if k.startswith("SLURM_")]:
        del env[k]  # never submit "from inside" a job of the outer environment
    return env


def _cluster_up() -> bool:
    try:
        out = subprocess.run(
            ["sinfo", "-h", "-N", "-n", "localhost", "-o", "%t"],
            capture_output=True,
            text=True,
            timeout=15,
        ).stdout
    except (OSError, subprocess.TimeoutExpired):
        return False
    return out.strip().rstrip("*~#!%$@^-") in {"idle", "mix", "alloc"}


def _why_skip() -> str | None:
    if importlib.util.find_spec("snakemake_executor_plugin_slurm") is None:
        return "snakemake-executor-plugin-slurm is not installed (pip install -e '.[slurm]')"
    missing = [
        t
        for t in ("munged", "slurmctld", "slurmd", "sbatch", "squeue", "scontrol")
        if shutil.which(t) is None and not Path("/usr/sbin", t).exists()
    ]
    if missing:
        return (
            f"SLURM/munge packages missing ({', '.join(missing)}): "
            "run `bash .ci/install-slurm.sh install` (Debian: munge slurmctld slurmd slurm-client)"
        )
    if os.geteuid() != 0 and not _cluster_up():
        return "no SLURM cluster is running and starting one needs root (.ci/install-slurm.sh)"
    return None


@pytest.fixture(scope="module")
def slurm_cluster():
    reason = _why_skip()
    if reason:
        pytest.skip(reason)
    started = False
    if not _cluster_up():
        started = True
        res = subprocess.run(
            ["bash", str(SCRIPT), "start"], capture_output=True, text=True, timeout=900
        )
        if res.returncode != 0:
            subprocess.run(["bash", str(SCRIPT), "stop"], capture_output=True, timeout=120)
            pytest.fail(f"one-node SLURM cluster did not come up:\n{res.stdout}\n{res.stderr}")
    try:
        yield
    finally:
        if started:
            subprocess.run(["bash", str(SCRIPT), "stop"], capture_output=True, timeout=120)


def _snakemake(workdir: Path, *args: str, timeout: float) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-m", "snakemake", "-s", SNAKEFILE, "--directory", str(workdir), *args]
    return subprocess.run(
        cmd, capture_output=True, text=True, cwd=workdir, env=_env(), timeout=timeout
    )


def _job_stats(log: str) -> Counter:
    """Snakemake's 'Job stats' table (rule -> count), without the target rule `all`."""
    block = log.split("Job stats:", 1)[1]
    counts: Counter = Counter()
    for line in block.splitlines()[3:]:
        parts = line.split()
        if len(parts) != 2 or not parts[1].isdigit():
            break
        if parts[0] not in ("all", "total"):
            counts[parts[0]] = int(parts[1])
    return counts


def _scontrol(jobid: str) -> dict[str, str]:
    out = subprocess.run(
        ["scontrol", "-o", "show", "job", jobid], capture_output=True, text=True, timeout=30
    ).stdout
    return dict(re.findall(r"(\w+)=(\S*)", out))


def _result_files(wd: Path) -> dict[str, bytes]:
    files = {}
    for base in (wd / "results", wd / "raw" / "simulated"):
        for p in sorted(base.rglob("*")):
            rel = p.relative_to(wd)
            if p.is_file() and rel.parts[:2] not in (
                ("results", "logs"),
                ("results", "benchmarks"),
            ):
                files[str(rel)] = p.read_bytes()
    return files


@pytest.fixture(scope="module")
def campaigns(slurm_cluster, tmp_path_factory):
    """The tiny 2-run campaign: run locally (the session's shared build, `snakemake --cores 2`),
    the jobs a local run of the default target has (a dry run in an empty folder), and the same
    campaign run through SLURM."""
    local = shared_campaign(tmp_path_factory)
    cfg = yaml.safe_dump(TINY)
    dry = tmp_path_factory.mktemp("dry")
    (dry / "tiny.yaml").write_text(cfg)
    res_dry = _snakemake(
        dry, "--profile", str(PROFILE_LOCAL), "--configfile", "tiny.yaml", "-n", timeout=300
    )
    assert res_dry.returncode == 0, res_dry.stderr[-3000:]

    slurm = tmp_path_factory.mktemp("slurm")
    (slurm / "tiny.yaml").write_text(cfg)
    t0 = time.monotonic()
    res_slurm = _snakemake(
        slurm,
        "--profile",
        str(PROFILE_SLURM),
        "--configfile",
        "tiny.yaml",
        # The jobs take seconds: poll often (MinJobAge must stay >= 3x this for squeue).
        "--slurm-init-seconds-before-status-checks",
        "2",
        "--slurm-keep-successful-logs",
        timeout=1800,
    )
    t_slurm = time.monotonic() - t0
    assert res_slurm.returncode == 0, res_slurm.stderr[-5000:]
    return {"local": local, "dry": res_dry, "slurm": (slurm, res_slurm, t_slurm)}


def test_every_job_ran_on_slurm(campaigns, capsys):
    res_dry = campaigns["dry"]
    _wd, res, t_slurm = campaigns["slurm"]
    log = res.stdout + res.stderr
    assert "Using profile" in log and "profiles/slurm" in log
    submitted = SUBMITTED.findall(log)
    run_ids = RUN_ID.findall(log)
    assert len(run_ids) == 1, "expected one 'SLURM run ID' line from the executor"
    rows = []
    for _snake_id, slurm_id, slurm_log in submitted:
        info = _scontrol(slurm_id)
        comment = info.get("Comment", "")
        # a group job is commented rule_<group>_<its rules, shortened with ...>
        m = re.fullmatch(r"rule_(run)_[\w.]+|rule_(\w+?)(?:_wildcards_(.*))?", comment)
        assert m, f"SLURM job {slurm_id}: unexpected comment {comment!r}"
        rows.append(
            {
                "id": slurm_id,
                "rule": m.group(1) or m.group(2),
                "wildcards": m.group(3) or "",
                "state": info.get("JobState"),
                "name": info.get("JobName"),
                "run_time": info.get("RunTime"),
                "log": Path(slurm_log),
            }
        )
    with capsys.disabled():
        print(f"\nSLURM run {run_ids[0]}: {len(rows)} jobs in {t_slurm:.0f} s")
        for r in rows:
            print(
                f"  SLURM job {r['id']:>5}  {r['rule']:<16} {r['wildcards']:<6} "
                f"{r['state']}  {r['run_time']}"
            )
    assert rows, "no 'submitted with SLURM jobid' lines in the Snakemake log"
    assert all(r["state"] == "COMPLETED" for r in rows), rows
    assert {r["name"] for r in rows} == set(run_ids)  # the plugin names jobs by its run id
    expected = _job_stats(res_dry.stdout + res_dry.stderr)
    # The profile groups each run's chain into one SLURM job ("run"): its rules are the ones its
    # batch log shows the inner Snakemake running.
    ran: Counter = Counter()
    groups = [r for r in rows if r["rule"] == "run"]
    lambda_jobs = [r for r in rows if r["rule"] == "lambda_study_case"]
    for r in rows:
        if r["rule"] == "run":
            # the group's own Snakemake is told its jobs: --target-jobs rule:wildcards ...
            targets = re.search(r"--target-jobs (.+?) --allowed-rules", r["log"].read_text())
            assert targets, f"{r['log']}: no --target-jobs in the group job's log"
            ran.update(tj.split(":")[0] for tj in targets.group(1).split())
        else:
            ran[r["rule"]] += 1
    assert ran == expected, f"jobs per rule on SLURM {dict(ran)} != local run {dict(expected)}"
    assert len(groups) == len(TINY["runs"]), "one group job per run"
    # The λ study's case jobs (lambda_study.cases_per_job cases each) run as SLURM jobs of their
    # own, side by side: one submission each, ungrouped.
    n_case_jobs = expected["lambda_study_case"]
    assert len(lambda_jobs) == n_case_jobs > 1, (n_case_jobs, len(lambda_jobs))
    assert len(rows) < sum(expected.values()) / 2, "grouping should cut the SLURM jobs"
    assert all(ran[rule] >= 1 for rule in expected)
    # Status came from squeue (no slurmdbd here), not from a fallback to sacct.
    assert "Falling back to 'sacct'" not in log
    # Each job's batch log (kept by --slurm-keep-successful-logs) shows the inner Snakemake of this
    # very environment running the rule to the end; no job failed to find `motonav`.
    smk_dir = str(Path(snakemake_pkg_file()).parent)
    for r in rows:
        text = r["log"].read_text()
        assert smk_dir in text, f"{r['log']}: not run by this environment's snakemake"
        assert "Finished job" in text, text[-2000:]
        assert "command not found" not in text and "No module named" not in text, text[-2000:]


def snakemake_pkg_file() -> str:
    spec = importlib.util.find_spec("snakemake")
    assert spec is not None and spec.origin is not None
    return spec.origin


def test_jobs_inherit_the_submitting_environment(slurm_cluster, tmp_path: Path):
    """sbatch --export=ALL, as the plugin submits: PATH, the interpreter and `motonav` carry over."""
    env = _env()
    env["MOTONAV_SLURM_PROBE"] = "probe-42"
    out = tmp_path / "probe.out"
    script = (
        'echo "probe=${MOTONAV_SLURM_PROBE}"; command -v motonav; '
        'python3 -c "import sys, pipeline; print(sys.prefix)"'
    )
    res = subprocess.run(
        [
            "sbatch",
            "--parsable",
            "--wait",
            "--export=ALL",
            "--mem",
            "200",
            "-t",
            "2",
            "-o",
            str(out),
            "--wrap",
            script,
        ],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
        cwd=tmp_path,
    )
    assert res.returncode == 0, res.stderr
    lines = out.read_text().split()
    assert lines[0] == "probe=probe-42"
    assert lines[1] == shutil.which("motonav", path=env["PATH"])
    assert (
        lines[2]
        == subprocess.run(
            ["python3", "-c", "import sys; print(sys.prefix)"],
            capture_output=True,
            text=True,
            env=env,
        ).stdout.strip()
    )


def test_slurm_results_are_byte_identical_to_a_local_run(campaigns):
    local = _result_files(campaigns["local"])
    slurm = _result_files(campaigns["slurm"][0])
    assert any(k.startswith("raw/simulated/") for k in local)
    assert "results/metrics.csv" in local and "results/sweep_lambda.parquet" in local
    assert sorted(slurm) == sorted(local)
    differ = [k for k in local if local[k] != slurm[k]]
    assert not differ, f"differ between the SLURM and the local run: {differ}"
