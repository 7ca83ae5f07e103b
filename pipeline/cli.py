"""``motonav``: one subcommand per workflow stage, so each runs and tests outside Snakemake.

Stage parameters arrive as JSON (the validated config section), which is what the Snakefile
passes; ``--config`` with a YAML file and a run id works by hand.
"""

from __future__ import annotations

import argparse
import importlib.abc
import json
import os
import sys
from typing import Any


def _load_config(path: str) -> dict[str, Any]:
    from pipeline.config import load_config

    return load_config(path)


def _params(args: argparse.Namespace) -> dict[str, Any]:
    if args.params:
        return json.loads(args.params)
    cfg = _load_config(args.config)
    return cfg


def _common(sp: argparse.ArgumentParser) -> None:
    """The options every stage subcommand takes: its parameters, as JSON or from a config."""
    sp.add_argument("--params", help="stage parameters as JSON (what the Snakefile passes)")
    sp.add_argument(
        "--config",
        default="config/config.yaml",
        help="campaign config (when --params is not given)",
    )
    sp.add_argument("--run", help="run id (with --config)")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="motonav", description=__doc__)
    sub = p.add_subparsers(dest="cmd", required=True)

    sp = sub.add_parser(
        "init",
        help="write a campaign config for real logs (topics, rest, bias, clock offsets, mounting)",
    )
    sp.add_argument("logs", nargs="+", help="MCAP logs (or Crossbow captures with --companion)")
    sp.add_argument("-o", "--out", help="config file to write (default: print it)")
    sp.add_argument(
        "--companion", action="append", default=[], help="companion log of a Crossbow capture"
    )
    sp.add_argument("--name", help="campaign name (default: the first log's folder)")
    sp.add_argument(
        "--vehicle-per-log",
        action="store_true",
        help="each log is its own vehicle (default: the logs of one call are one vehicle, and "
        "each run is calibrated on the others)",
    )

    from pipeline.stages.registry import add_subcommands

    # Only the stage being run is imported (its numerics are slow to import); --help lists all.
    wanted = argv if argv is not None else sys.argv[1:]
    only = wanted[0] if wanted and not wanted[0].startswith("-") else None
    add_subcommands(sub, _common, only)
    sp = sub.add_parser(
        "budget", help="gyro error allowed for a lateral error after a distance (eq. E.17)"
    )
    sp.add_argument(
        "--lateral-error",
        type=float,
        required=True,
        metavar="M",
        help="allowed lateral error e_y [m]",
    )
    sp.add_argument(
        "--distance", type=float, required=True, metavar="M", help="distance travelled D [m]"
    )
    sp.add_argument(
        "--speed", type=float, required=True, metavar="M/S", help="constant speed v [m/s]"
    )
    sp = sub.add_parser(
        "inspect", help="topics, types, counts, rates and time span of an MCAP file"
    )
    sp.add_argument("file")

    from pipeline.archive import add_arguments as add_archive_arguments

    add_archive_arguments(
        sub.add_parser("archive", help="one byte-reproducible archive of the campaign")
    )
    args = p.parse_args(argv)
    from pipeline.errors import MotonavError

    try:
        return _dispatch(args)
    except MotonavError as e:  # input refused: one line naming file and place, no traceback
        print(f"motonav {args.cmd}: error: {e.one_line()}", file=sys.stderr)
        return 2
    except (ValueError, OSError) as e:
        print(f"motonav {args.cmd}: error: {e}", file=sys.stderr)
        return 2
    finally:
        if os.environ.get(PEAK_RSS_ENV):
            _print_peak_rss(args.cmd)


#: Set (to anything) to have every command end with its peak RSS on stderr (the job's log):
#: the kernel's high-water mark, exact, where Snakemake's benchmark files sample RSS every 30 s
#: after a job's first 15 s and miss short peaks (benchmarks/bench_campaign_scale.py reads it).
PEAK_RSS_ENV = "MOTONAV_PEAK_RSS"
PEAK_RSS_LINE = "motonav {cmd}: peak RSS {mb:.1f} MB"


def _print_peak_rss(cmd: str) -> None:
    import resource

    kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB on Linux
    print(PEAK_RSS_LINE.format(cmd=cmd, mb=kib / 1024.0), file=sys.stderr)


def _dispatch(args: argparse.Namespace) -> int:
    """The commands that are not stages, then the stage named by ``args.cmd``."""
    if args.cmd == "budget":
        import numpy as np

        from pipeline.core.error_budget import gyro_error_allowed

        a = gyro_error_allowed(args.lateral_error, args.distance, args.speed)
        print(
            f"lateral error below {args.lateral_error:g} m after {args.distance:g} m at {args.speed:g} m/s "
            f"({a.duration_s:.1f} s) needs (eq. E.17):"
        )
        print(
            f"  |∫ δω₃ dt| < {a.integrated_rad * 1e3:.3f} mrad = {np.rad2deg(a.integrated_rad):.4f}°"
        )
        bias = np.rad2deg(a.bias_rad_s)
        print(f"  a constant gyro bias below {bias:.5f} °/s = {bias * 3600:.1f} °/h")
        return 0
    if args.cmd == "inspect":
        from pipeline.io.mcap import inspect

        rows = inspect(args.file)
        print(f"{'topic':<28} {'schema':<40} {'count':>9} {'rate_hz':>9} {'span_s':>9}")
        for r in rows:
            span = (
                (r["t_end_ns"] - r["t_start_ns"]) * 1e-9
                if r["t_start_ns"] is not None
                else float("nan")
            )
            print(
                f"{r['topic']:<28} {r['schema']:<40} {r['message_count']:>9} {r['rate_hz'] or 0:>9.2f} {span:>9.2f}"
            )
        return 0
    if args.cmd == "init":
        from pipeline.init_campaign import init_campaign

        text = init_campaign(
            args.logs,
            args.out,
            args.companion,
            args.name,
            vehicle_per_log=args.vehicle_per_log,
            echo=lambda line: print(line, file=sys.stderr if not args.out else sys.stdout),
        )
        if not args.out:
            print(text, end="")
        return 0
    if args.cmd == "archive":
        from pipeline.archive import run as archive

        return archive(args)
    from pipeline.stages.registry import run_stage

    prm = _params(args)
    if not args.params:  # a full config by hand: select the run's pieces like the Snakefile does
        from pipeline.config import stage_params

        prm = stage_params(prm, args.cmd, args.run)
    run_stage(args.cmd, args, prm)
    return 0


class _HidePandas(importlib.abc.MetaPathFinder):
    """An import finder that says pandas is not installed."""

    def find_spec(self, fullname: str, path: Any = None, target: Any = None) -> None:
        if fullname == "pandas" or fullname.startswith("pandas."):
            raise ModuleNotFoundError(
                f"No module named {fullname!r} (hidden from motonav's process)", name=fullname
            )


def console_main() -> int:
    """The ``motonav`` executable: :func:`main` in a process where pandas is not importable.

    pyarrow probes for pandas objects whenever it converts arrays (``pa.array``, ``to_numpy``)
    and imports pandas the first time it does, wherever pandas is installed (the ``slurm``
    extra's executor plugin pulls it in): 0.2-0.35 s of every job's start-up, for objects this
    package never hands it. Hidden, pyarrow takes the path it takes where pandas is absent, as
    on a plain ``pip install -e .``. Only the executable does this: :func:`main`, called in a
    Python process of one's own, leaves the process's imports alone.
    """
    if "pandas" not in sys.modules:
        sys.meta_path.insert(0, _HidePandas())
    return main()


if __name__ == "__main__":
    sys.exit(console_main())
