"""``motonav init LOG... -o config.yaml``: a campaign config for real logs that runs as written.

For every log it finds the topics by their schema, runs the ingest and condition stages once in a
scratch folder with the settings it is about to write (mounting and clock offsets estimated,
rest anywhere, bias from the motion where there is no rest, the speed checked against GNSS), and
writes what it found as comments beside each choice, so the config says what it was based on.
It prints a short summary per log. Nothing under the logs' folders is written.

The config it writes has no survey (real roads are not the thesis's block): runs are scored
against their reference (GNSS), from its first motion, for at most
``score.window.max_s`` seconds.
"""

from __future__ import annotations

import copy
import json
import re
import tempfile
from pathlib import Path
from typing import Any

import yaml

#: Speed message types in order of preference (a twist is the vehicle's speed; an odometry
#: message may also be the reference).
SPEED_SCHEMAS = (
    "geometry_msgs/msg/TwistStamped",
    "geometry_msgs/msg/TwistWithCovarianceStamped",
    "std_msgs/msg/Float64",
    "nav_msgs/msg/Odometry",
)
REFERENCE_SCHEMAS = ("sensor_msgs/msg/NavSatFix", "nav_msgs/msg/Odometry")


def run_id_for(path: str, taken: set[str]) -> str:
    """The file stem as a run id (letters, digits, - and _), made unique."""
    stem = re.sub(r"[^A-Za-z0-9_-]", "_", Path(path).stem) or "run"
    rid, k = stem, 2
    while rid in taken:
        rid, k = f"{stem}_{k}", k + 1
    taken.add(rid)
    return rid


def _best(rows: list[dict[str, Any]], schemas: tuple[str, ...], exclude: set[str]) -> str | None:
    """The topic of the first schema in ``schemas`` that has one; the busiest if several."""
    for sch in schemas:
        cand = [r for r in rows if r["schema"] == sch and r["topic"] not in exclude]
        if cand:
            return max(cand, key=lambda r: (r["message_count"], r["topic"]))["topic"]
    return None


def choose_topics(rows: list[dict[str, Any]], src: str) -> dict[str, str | None]:
    """IMU, speed and reference topics of one log, by schema."""
    imu = _best(rows, ("sensor_msgs/msg/Imu",), set())
    if imu is None:
        listing = ", ".join(f"{r['topic']} [{r['schema']}]" for r in rows) or "none"
        raise ValueError(f"{src}: no sensor_msgs/msg/Imu topic; topics: {listing}")
    ref = _best(rows, ("sensor_msgs/msg/NavSatFix",), set())
    speed = _best(rows, SPEED_SCHEMAS, {ref} if ref else set())
    if speed is None and ref is None:
        listing = ", ".join(f"{r['topic']} [{r['schema']}]" for r in rows)
        raise ValueError(
            f"{src}: no forward-speed topic (one of {', '.join(SPEED_SCHEMAS)}) and no GNSS "
            f"track to take a speed from; topics: {listing}"
        )
    if ref is None:
        ref = _best(rows, ("nav_msgs/msg/Odometry",), {speed})
    return {"imu": imu, "speed": speed, "reference": ref, "wheel_ticks": None}


def campaign_config(
    runs: dict[str, dict[str, Any]],
    topics: dict[str, dict[str, Any]],
    name: str,
    vehicle_per_log: bool = False,
) -> dict[str, Any]:
    """The config ``init`` writes (before validation fills the schema's defaults)."""
    common = next(iter(topics.values()))
    same = all(t == common for t in topics.values())
    have_ref = any(t["reference"] for t in topics.values())
    cfg_runs = {}
    for rid, run in runs.items():
        r = dict(run)
        # The logs of one init call are one vehicle (calibrated on each other), unless asked.
        r["vehicle"] = rid if vehicle_per_log else name
        if not same:
            r["topics"] = topics[rid]
        if topics[rid]["speed"] is None and topics[rid]["reference"]:
            # No speed stream (a phone log): the GNSS ground speed stands in, said in the config.
            r["speed_from_reference"] = True
        cfg_runs[rid] = r
    cfg: dict[str, Any] = {
        "campaign": {"name": name, "description": "written by motonav init"},
        "runs": cfg_runs,
        "ingest": {
            "topics": common if same else {"imu": None, "speed": None, "reference": None},
            "imu_mounting_rotation": "estimate",
            "stream_clock_offsets": {"speed": "estimate", "reference": "estimate"},
        },
        "condition": {
            "use_reference": have_ref,
            "bias": "auto",
            "stationary": {"adaptive_gyro_threshold": True},
        },
        "navigate": {
            "initial_pose": "reference" if have_ref else "survey",
            "algorithms": ["basic", "noroll", "simplified"],
            # The fused roll needs the roll-rate gyro (x); without one it equals the pendulum.
            "roll_models": ["pendulum", "toroidal", "fused"],
        },
        "score": {"window": {"max_s": 100.0}},
    }
    if have_ref:
        cfg["calibration"] = calibration_section(cfg_runs)
    if not have_ref:
        for r in cfg_runs.values():
            r["start"] = {"east_m": 0.0, "north_m": 0.0, "heading_deg": 0.0}
    return cfg


#: What ``init`` calibrates where the logs have GNSS (issue #27): the speed scale (each percent
#: is 1 m along-track per 100 m) and, fitted on the run itself only, the yaw gyro's residual
#: bias (another run's bias is not this run's: it changes at every power-on). The gyro scale
#: and λ are left to the user: on short logs their fits are noisier than what they correct.
INIT_CALIBRATION_FIT = ["speed_scale"]


def calibration_section(runs: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """``calibration`` for ``init``'s config: each run fitted on its vehicle's other runs where
    the vehicle has more than one (leave-one-run-out: every sample of a run is scored), else on
    its own first 30 s of motion (window; the development logs are 40-150 s long), where the
    gyro's residual bias is fitted too."""
    by_vehicle: dict[str, int] = {}
    for r in runs.values():
        by_vehicle[r.get("vehicle", "")] = by_vehicle.get(r.get("vehicle", ""), 0) + 1
    shared = any(v and n > 1 for v, n in by_vehicle.items())
    return {
        "fit": list(INIT_CALIBRATION_FIT) + ([] if shared else ["gyro_bias"]),
        "split": "other_runs" if shared else "window",
        "seconds": 30.0,
    }


def analyse(src: str, run_id: str, cfg: dict[str, Any]) -> dict[str, Any]:
    """Ingest and condition one run in a scratch folder with ``cfg``; what they found."""
    from pipeline.config import stage_params
    from pipeline.stages.condition import condition_run
    from pipeline.stages.ingest import ingest

    with tempfile.TemporaryDirectory(prefix="motonav-init-") as tmp:
        prm = stage_params(cfg, "ingest", run_id)
        ingest(src, tmp, prm["ingest"], prm["run"])
        qa = json.loads((Path(tmp) / "qa.json").read_text())
        c = stage_params(cfg, "condition", run_id)
        try:
            condition_run(
                Path(tmp) / "imu.parquet",
                Path(tmp) / "speed.parquet",
                Path(tmp) / "signals.parquet",
                Path(tmp) / "condition.json",
                c["condition"],
                Path(tmp) / "wheel_ticks.parquet",
                c["wheel_radius_m"],
                Path(tmp) / "reference.parquet",
            )
            cond = json.loads((Path(tmp) / "condition.json").read_text())
        except ValueError as e:
            cond = {"error": str(e)}
    return {"qa": qa, "condition": cond}


def _fmt_offsets(qa: dict[str, Any]) -> str:
    off = qa.get("clock_offset")
    if not isinstance(off, dict):
        return str(off)
    parts = []
    for k, v in sorted(off.items()):
        if v.get("applied") and "quality" in v:
            pm = (
                f" ± {v['offset_sigma_s']:.3f} s"
                if v.get("offset_sigma_s") is not None
                else " (± unknown: too few blocks)"
                if "offset_sigma_s" in v
                else ""
            )
            parts.append(f"{k} {v['offset_s']:+.3f} s{pm} (quality {v['quality']:.2f})")
        elif v.get("applied"):
            parts.append(f"{k} {v['offset_s']:+.3f} s (given)")
        else:
            parts.append(f"{k} not applied: {v.get('reason', '')}")
    return "; ".join(parts)


def _fmt_mounting(m: dict[str, Any]) -> str:
    if not m.get("applied"):
        return f"identity ({m.get('reason', 'given')})"
    yaw = (
        f"yaw {m['yaw_deg']:.1f}° ± {m['yaw_sigma_deg']:.1f}°"
        if m.get("yaw_sigma_deg") is not None
        else "yaw not observable (0)"
    )

    def pm(key: str) -> str:
        if m.get(key) is not None:
            return f" ± {m[key]:.2f}°"
        return " (± unknown: one stretch)" if m.get("stretches", 0) < 2 else " (± unknown: rest)"

    tilt = (
        f"from {m['stretches']} straight, steady stretches"
        if m.get("tilt_from") == "straight_stretches"
        else f"FALLBACK from {m.get('stretches', 0)} rest(s): {m.get('warning', '')}"
        if m.get("fallback")
        else ""
    )
    return (
        f"roll {m['roll_deg']:.1f}°{pm('roll_sigma_deg')}, "
        f"pitch {m['pitch_deg']:.1f}°{pm('pitch_sigma_deg')}, {yaw}"
        + (f"; tilt {tilt}" if tilt else "")
    )


def summary_lines(run_id: str, src: str, found: dict[str, Any]) -> list[str]:
    """A short human summary of one log (printed, and written as the run's comment)."""
    qa, cond = found["qa"], found["condition"]
    imu = qa["imu"]
    lines = [
        f"{run_id}: {src}",
        f"  duration {imu.get('span_s', 0):.1f} s; IMU {imu.get('rate_mean_hz') or 0:.1f} Hz mean "
        f"({imu.get('rate_hz') or 0:.1f} median), speed {qa['speed'].get('rate_mean_hz') or 0:.1f} Hz"
        + (
            f", reference {qa['reference'].get('rate_mean_hz') or 0:.1f} Hz with "
            f"{qa['reference'].get('gaps_over_0_5s', 0)} gaps > 0.5 s"
            if "reference" in qa
            else ", no reference"
        ),
        f"  clock offsets: {_fmt_offsets(qa)}",
        f"  mounting: {_fmt_mounting(qa.get('mounting', {}))}",
    ]
    if "error" in cond:
        lines.append(f"  condition: {cond['error']}")
        return lines
    rests = cond.get("stationary_intervals_s", [])
    lines.append(
        "  rest: "
        + (", ".join(f"{a:.1f}-{b:.1f} s" for a, b in rests) if rests else "none found")
        + f"; gyro bias by {cond['bias_method']}"
        + (
            f" (± {cond['bias_sigma_rad_s']:.4f} rad/s)"
            if cond.get("bias_sigma_rad_s") is not None
            else ""
        )
    )
    chk = cond.get("speed_check")
    if chk:
        sc, sc_s = chk.get("scale_reference_over_speed"), chk.get("scale_sigma")
        lines.append(
            "  speed vs reference: "
            + (f"reference/speed = {sc:.3f}" if sc is not None else "")
            + (f" ± {sc_s:.3f}" if sc is not None and sc_s is not None else "")
            + ("; " if sc is not None else "")
            + f"{chk['speed_while_reference_and_imu_stand_s']:.1f} s of speed while the "
            f"reference and the gyro stand (set to 0), "
            f"{chk['speed_zero_while_reference_moves_s']:.1f} s of zero speed while it moves"
        )
    return lines


def units_verdict(run_id: str, found: dict[str, Any]) -> dict[str, Any]:
    """What ``found`` (an :func:`analyse` result) says of the log's units and signs.

    Returns ``{"fix": units keys to write (may be empty), "lines": one per problem, naming it with
    its figure, "refuse": a one-line reason or None}`` (:func:`pipeline.stages.units.problems`).
    """
    import numpy as np

    from pipeline.stages.units import problems, up_sensor_axis

    qa = found["qa"]
    u = qa.get("units")
    if not u:  # a Crossbow capture: its scales are the ingest.crossbow keys
        return {"fix": {}, "lines": [], "refuse": None}
    m = qa.get("mounting", {})
    rot = m.get("rotation_flu_from_sensor")
    rot = rot if isinstance(rot, list) else None
    given = u["given"]
    found_problems = problems(u["check"], given, up_sensor_axis(rot))
    if str(m.get("up_axis_check", "")).startswith("flipped") and rot is not None:
        # The mounting was turned upside down because the yaw gyro turned against the GNSS
        # course. Before that half turn the accelerometer put the sensor's axis k up: if that
        # axis points up (+), the accelerometer is right and the yaw gyro is mirrored; if down
        # (−), the accelerometer reports acceleration (−g) and the half turn stands.
        pre_up = -np.asarray(rot, np.float64)[2]
        k = int(np.argmax(np.abs(pre_up)))
        if pre_up[k] > 0.9:
            signs = [int(v) for v in given["gyro_signs"]]
            signs[k] = -signs[k]
            found_problems.append(
                {
                    "what": f"yaw gyro mirrored (sensor {'xyz'[k]} turns against the GNSS "
                    "course while the accelerometer has it pointing up)",
                    "figure": f"yaw gyro vs course: correlation {m.get('up_axis_quality', 0):+.2f}"
                    f", {m.get('flipped_quality', 0):+.2f} mirrored",
                    "fix": {"gyro_signs": signs},
                }
            )
    fix: dict[str, Any] = {}
    lines = []
    refuse = None
    for pr in found_problems:
        if "refuse" in pr:
            refuse = refuse or f"{pr['what']}: {pr['figure']}; cannot tell the fix: {pr['refuse']}"
            lines.append(f"  units: {pr['what']}: {pr['figure']}; refused ({pr['refuse']})")
            continue
        fix.update(pr["fix"])
        wrote = ", ".join(f"{k}: {v}" for k, v in pr["fix"].items())
        lines.append(
            f"  units: {pr['what']}: {pr['figure']}; fixed: runs.{run_id}.units {{{wrote}}}"
        )
    return {"fix": fix, "lines": lines, "refuse": refuse}


def _comment(lines: list[str], indent: str = "") -> str:
    return "".join(f"{indent}# {ln}\n" for ln in lines)


def render(
    cfg: dict[str, Any], notes: dict[str, list[str]], left_out: list[str] | None = None
) -> str:
    """The config as YAML, each run preceded by what ``init`` found in its log."""
    head = [
        "motonav campaign config written by `motonav init`; it runs as written:",
        "  snakemake --cores 2 --configfile THIS_FILE",
        "Every key is documented in config/schema.yaml. What the choices below rest on:",
        "- no survey: real roads are not the thesis's block; runs are scored against their",
        "  reference (GNSS) from its first motion (navigate.initial_pose:",
        "  reference), for at most score.window.max_s seconds. A surveyed road can be added",
        "  per run (runs.<run>.survey) or for the campaign (survey).",
        "- ingest.imu_mounting_rotation: estimate - roll/pitch of the mount from the mean",
        "  specific force over straight, steady stretches while moving (rest only as a flagged",
        "  fallback), yaw from forward acceleration vs d(speed)/dt (qa.json says which held).",
        "- ingest.stream_clock_offsets: estimate - cross-correlation of the yaw gyro with the",
        "  reference's course rate (and of accelerations for the speed), refused below",
        "  ingest.clock_offset_min_quality.",
        "- condition.bias: auto - mean over rest intervals anywhere in the log; without rest, fitted",
        "  to the reference's course rate (bias: course) or the median yaw rate over motion.",
        "- condition.use_reference: GNSS decides rest where it can, and speed that reads motion",
        "  while GNSS and the gyro agree the vehicle stands is set to 0 (condition.speed_check).",
        "- direction only sets the sign convention of cross-track error (no survey: unused).",
        "- runs.<run>.units: written only where a log's figures show a unit or sign mistake (yaw",
        "  gyro against the GNSS course rate, speed against the GNSS ground speed, the specific",
        "  force at rest); the run's comment names the figure.",
        "- calibration (with GNSS): the speed scale fitted on the reference, with its ±, never on",
        "  what is scored: split other_runs fits each run on its vehicle's other runs",
        "  (runs.<run>.vehicle; --vehicle-per-log makes each log its own vehicle); split window",
        "  on the run's first calibration.seconds of motion (with the yaw gyro's residual bias),",
        "  whose samples are then left out of its scores. Results: results/<run>/calibration.json.",
        "- outages (with GNSS): results/<run>/outages.parquet and reports/outages.png give the",
        "  error after 10-100 s of dead reckoning from the GNSS pose, against constant-velocity",
        "  extrapolation and the naive Basic path.",
    ]
    if left_out:
        head += ["", "Logs left out (the stages could not take them):", *left_out]
    out = _comment(head) + "\n"
    body = copy.deepcopy(cfg)
    runs = body.pop("runs")
    order = ["campaign", "runs", "ingest", "condition", "navigate", "score", "calibration"]
    for key in order:
        if key == "runs":
            out += "runs:\n"
            for rid, run in runs.items():
                out += _comment(notes.get(rid, []), "  ")
                out += (
                    "  "
                    + yaml.safe_dump({rid: run}, sort_keys=False, width=100)
                    .replace("\n", "\n  ")
                    .rstrip()
                    + "\n"
                )
            out += "\n"
        elif key in body:
            out += yaml.safe_dump({key: body[key]}, sort_keys=False, width=100) + "\n"
    return out


def _fix_units(
    rid: str, src: str, cfg: dict[str, Any], found: dict[str, Any], full: dict[str, Any]
) -> tuple[dict[str, Any], dict[str, Any], dict[str, Any]]:
    """Units and signs: a fix is written into the run (``cfg`` changed in place) and the log
    analysed again with it (the rest, bias, offsets and mounting all depend on them); a figure
    that cannot tell sets the verdict's ``refuse`` (the log is then left out, in one line).
    Returns the analysis, the verdict and the validated config the analysis used."""
    from snakemake.utils import validate

    from pipeline.config import schema_path

    verdict = units_verdict(rid, found)
    if verdict["fix"] and not verdict["refuse"]:
        cfg["runs"][rid]["units"] = dict(verdict["fix"])
        full = copy.deepcopy(cfg)
        validate(full, str(schema_path()))
        try:
            found = analyse(src, rid, full)
        except (ValueError, OSError) as e:
            verdict["refuse"] = f"with the fix {verdict['fix']}: {e}"
        again = units_verdict(rid, found) if not verdict["refuse"] else None
        if again and (again["fix"] or again["refuse"]):
            verdict["refuse"] = f"the units fix {verdict['fix']} did not hold: " + "; ".join(
                ln.strip() for ln in again["lines"]
            )
    return found, verdict, full


def init_campaign(
    logs: list[str],
    out: str | None,
    companions: list[str] | None = None,
    name: str | None = None,
    echo: Any = print,
    vehicle_per_log: bool = False,
) -> str:
    """Write (or return) the config for ``logs``; prints the per-log summary through ``echo``."""
    from snakemake.utils import validate

    from pipeline.io.mcap import inspect

    if not logs:
        raise ValueError("motonav init: give at least one log")
    companions = list(companions or [])
    taken: set[str] = set()
    runs: dict[str, dict[str, Any]] = {}
    topics: dict[str, dict[str, Any]] = {}
    crossbow: dict[str, str] = {}
    pre_left: list[str] = []
    for src in logs:
        if not Path(src).is_file():
            raise FileNotFoundError(f"motonav init: {src}: no such file")
        rid = run_id_for(src, taken)
        if src.endswith((".xbow", ".bin", ".raw")) or (companions and not src.endswith(".mcap")):
            if not companions:
                raise ValueError(
                    f"motonav init: {src} is not an MCAP file; a Crossbow capture needs "
                    "--companion LOG (its speed / wheel-tick log)"
                )
            crossbow[rid] = companions.pop(0)
            runs[rid] = {
                "direction": "cw",
                "input": src,
                "format": "crossbow",
                "companion_log": crossbow[rid],
            }
            topics[rid] = {"imu": None, "speed": None, "reference": None, "wheel_ticks": None}
            continue
        try:
            topics[rid] = choose_topics(inspect(src), src)
        except ValueError as e:  # McapIngestError too: not a readable log, or no IMU in it
            pre_left.append(f"{src}: {e}")
            echo(f"{rid}: left out: {e}")
            continue
        runs[rid] = {"direction": "cw", "input": src}
    if not runs:
        raise ValueError("motonav init: no log could be used: " + "; ".join(pre_left))
    # A Crossbow run has no topics: the MCAP runs' topics decide the campaign's.
    mcap_topics = {r: t for r, t in topics.items() if r not in crossbow} or topics
    cfg = campaign_config(
        runs, mcap_topics, name or Path(logs[0]).resolve().parent.name, vehicle_per_log
    )
    for rid in crossbow:
        cfg["runs"][rid].pop("topics", None)
    full = copy.deepcopy(cfg)
    from pipeline.config import schema_path

    validate(full, str(schema_path()))
    notes: dict[str, list[str]] = {}
    left_out: list[str] = list(pre_left)
    for rid, run in runs.items():
        if rid in crossbow:
            notes[rid] = [f"{rid}: Crossbow capture {run['input']} with {crossbow[rid]}"]
        else:
            try:
                found = analyse(run["input"], rid, full)
            except (ValueError, OSError) as e:
                # A log the stages cannot take would stop the whole campaign: leave it out,
                # and say so at the top of the config.
                left_out.append(f"{run['input']}: {e}")
                echo(f"{rid}: left out: {e}")
                continue
            found, verdict, full = _fix_units(rid, run["input"], cfg, found, full)
            if verdict["refuse"]:
                msg = f"{run['input']}: {verdict['refuse']}"
                left_out.append(msg)
                echo(f"{rid}: left out: {verdict['refuse']}")
                continue
            if "error" in found["condition"]:
                left_out.append(f"{run['input']}: {found['condition']['error']}")
                echo(f"{rid}: left out: {found['condition']['error']}")
                continue
            notes[rid] = summary_lines(rid, run["input"], found) + verdict["lines"]
        for ln in notes[rid]:
            echo(ln)
    for rid in [r for r in cfg["runs"] if r not in notes]:
        del cfg["runs"][rid]
    if not cfg["runs"]:
        raise ValueError("motonav init: no log could be used: " + "; ".join(left_out))
    if "calibration" in cfg:  # the runs left out may have left a vehicle alone
        cfg["calibration"] = calibration_section(cfg["runs"])
    text = render(cfg, notes, left_out)
    if out:
        Path(out).write_text(text)
        echo(f"wrote {out}: snakemake --cores 2 --configfile {out}")
    return text
