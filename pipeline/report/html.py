"""The campaign HTML page: ``model.py`` says what each section shows, ``templates/`` lays it out.

``campaign_report`` reads the stage outputs into a :class:`pipeline.report.model.Page`, renders
``templates/page.html.j2`` (which includes one template per section) and writes
``index.html`` and the metrics CSV.
"""

from __future__ import annotations

import csv
import html
import json
from pathlib import Path
from typing import Any

from jinja2 import Environment, PackageLoader, StrictUndefined, select_autoescape
from markupsafe import Markup

from pipeline import __version__
from pipeline.io.tables import read_sweep_table
from pipeline.report.model import (
    METRIC_COLUMNS,
    campaign_page,
    lambda_study_model,
)


def _escape(value: Any) -> Markup:
    """Every value a template prints, escaped as the page always was: ``html.escape``.

    Jinja's own escaping (markupsafe) writes ``&#39;`` and ``&#34;`` where ``html.escape``
    writes ``&#x27;`` and ``&quot;``; both are correct HTML, but the page's bytes (checked by
    ``benchmarks/check_byte_identical.py``) come from the latter. Markup (a macro's or a
    ``caller()``'s output) is already HTML and passes through."""
    if isinstance(value, Markup):
        return value
    return Markup(html.escape(str(value)))


def environment() -> Environment:
    """The templates' environment: HTML autoescaped, one template line per page line."""
    env = Environment(
        loader=PackageLoader("pipeline.report", "templates"),
        autoescape=select_autoescape(enabled_extensions=("html.j2",)),
        finalize=_escape,
        undefined=StrictUndefined,  # a misspelt field fails the render, not blanks a cell
        # Block tags on their own line leave no blank line; a section ends with a newline.
        trim_blocks=True,
        lstrip_blocks=True,
        keep_trailing_newline=True,
    )
    env.filters["f"] = format  # {{ x|f(".3f") }}: Python's format spec, as the model's cells
    return env


def render_section(name: str, **context: Any) -> str:
    """One section template (``templates/<name>.html.j2``) rendered alone."""
    return environment().get_template(f"{name}.html.j2").render(**context)


def lambda_study_section(ls: dict[str, Any]) -> list[str]:
    """The λ study's section (without its figure) as page lines."""
    return render_section("lambda_study", s=lambda_study_model(ls, [])).splitlines()


def write_metrics_csv(rows: list[dict[str, Any]], out_table: str) -> None:
    """Every metric of every path, one row each, the page's columns (empty where missing), then
    the outage score's columns (issue #27) in order of outage length."""
    Path(out_table).parent.mkdir(parents=True, exist_ok=True)
    keys = [k for k, _, _ in METRIC_COLUMNS]
    outage = {k for r in rows for k in r if k.startswith("outage_")}

    def by_length(k: str) -> tuple[float, int]:
        head, _, tail = k.rpartition("_")
        n = float((tail if tail.endswith("s") else head.rpartition("_")[2]).rstrip("s"))
        return n, ["windows", "median", "p95"].index(k.split("_")[1])

    keys += sorted(outage, key=by_length)
    with open(out_table, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys, extrasaction="ignore", lineterminator="\n")
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in keys})


def campaign_report(
    metrics: list[str],
    figures: list[str],
    sweep_table: str,
    sweep_figure: str,
    out_dir: str,
    params: dict[str, Any],
    out_table: str | None = None,
    *,
    qa: list[str] = (),
    conditions: list[str] = (),
    gis: list[str] = (),
    foxglove: list[str] = (),
    montage: str | None = None,
    extra_json: list[str] = (),
    extra_figures: list[str] = (),
) -> None:
    """The campaign page: every metric of every path of every run, and every figure."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if out_table:
        docs = [json.loads(Path(m).read_text()) for m in metrics]
        rows = [r for d in docs for r in d["metrics"] + d.get("outage_rows", [])]
        write_metrics_csv(rows, out_table)
    page = campaign_page(
        metrics,
        figures,
        read_sweep_table(sweep_table).to_pydict(),
        sweep_figure,
        out,
        params,
        qa=qa,
        conditions=conditions,
        gis=gis,
        foxglove=foxglove,
        montage=montage,
        extra_json=extra_json,
        extra_figures=extra_figures,
        version=__version__,
    )
    (out / "index.html").write_text(environment().get_template("page.html.j2").render(page=page))
