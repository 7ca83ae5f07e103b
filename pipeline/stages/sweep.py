"""Stage ``sweep``: the Basic Algorithm over a λ grid for one run, scored, as one tidy table."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from pipeline.campaign import lambda_grid, survey_from_config
from pipeline.core.metrics import distance_travelled, first_lap_index
from pipeline.core.sweep import sweep_lambda
from pipeline.io.tables import read_table
from pipeline.stages.navigate import initial_pose


def sweep_run(
    signals_path: str | Path,
    reference_path: str | Path,
    out_path: str | Path,
    run_id: str,
    run: dict[str, Any],
    survey_cfg: dict[str, Any],
    navigate: dict[str, Any],
    sweep: dict[str, Any],
) -> None:
    sig, _ = read_table(signals_path, "signals")
    survey = survey_from_config(survey_cfg)
    pose0 = initial_pose(navigate["initial_pose"], run, survey_cfg, reference_path)
    t, u, w = sig["t_ns"], sig["speed_mps"], sig["gyro_z"]
    dist = distance_travelled(t, u)
    lap = first_lap_index(dist, survey.perimeter_m)
    lambdas = lambda_grid(sweep["lambda"])
    m = sweep_lambda(
        t,
        u,
        w,
        pose0,
        lambdas,
        survey,
        run["direction"],
        dist,
        lap,
        max_roll=np.deg2rad(navigate["max_roll_deg"]),
    )
    k = lambdas.size
    table = pa.table(
        {
            "run": pa.array([run_id] * k),
            "direction": pa.array([run["direction"]] * k),
            "algorithm": pa.array(["basic"] * k),
            "roll_model": pa.array(["pendulum"] * k),
            "lambda": pa.array(lambdas),
            "duration_s": pa.array(np.full(k, (int(t[-1]) - int(t[0])) * 1e-9)),
            **{key: pa.array(v) for key, v in m.items()},
        }
    ).replace_schema_metadata(
        {"motonav": f'{{"table": "sweep", "initial_pose_policy": "{navigate["initial_pose"]}"}}'}
    )
    Path(out_path).parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(table, out_path, compression="zstd")
