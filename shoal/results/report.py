"""One HTML page per run: the figures of results/plots.py and the summary table (summary.json).

Reads only RUN_DIR/run.mcap, RUN_DIR/summary.json and RUN_DIR/scenario.toml; writes
RUN_DIR/plots/*.png and RUN_DIR/report.html, one self-contained file (the figures embedded as
base64 data URIs) that can be mailed or attached on its own.
"""

from __future__ import annotations

import base64
import html
import json
from pathlib import Path
from typing import Any

from shoal.errors import ShoalError
from shoal.results.plots import write_plots
from shoal.results.recording import Recording, load_recording, load_scenario

TITLES = {"trajectories": "Trajectories", "path_error": "Path-error norms",
          "controls": "Control signals and saturation", "path_variables":
          "Path variables and coordination errors", "consensus": "Consensus and correction terms",
          "barriers": "Barrier values", "disturbance": "Disturbance estimates"}


def load_summary(run_dir: Path) -> dict[str, Any]:
    path = run_dir / "summary.json"
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        return {}
    except (OSError, json.JSONDecodeError) as exc:
        raise ShoalError(f"{path}: cannot read: {exc}") from None
    return data if isinstance(data, dict) else {"summary": data}


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, (dict, list)):
        return html.escape(json.dumps(v))
    return html.escape(str(v))


def _flatten(d: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        name = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flatten(v, f"{name}."))
        else:
            out[name] = v
    return out


def summary_tables(summary: dict[str, Any]) -> str:
    """Per-vehicle metrics (summary['vehicles'], a list of rows with an 'id', docs/summary.md)
    as one table, one row per vehicle; the rest as rows."""
    parts = []
    vehicles = summary.get("vehicles")
    if isinstance(vehicles, list) and all(isinstance(v, dict) for v in vehicles):
        rows = {v.get("id", i + 1): _flatten({k: x for k, x in v.items() if k != "id"})
                for i, v in enumerate(vehicles)}
        cols = list(dict.fromkeys(c for r in rows.values() for c in r))  # summary's order
        head = "".join(f"<th>{html.escape(c)}</th>" for c in cols)
        body = "".join(f"<tr><th>{html.escape(str(vid))}</th>"
                       + "".join(f"<td>{_fmt(r.get(c, ''))}</td>" for c in cols) + "</tr>"
                       for vid, r in rows.items())
        parts.append(f"<table><tr><th>vehicle</th>{head}</tr>{body}</table>")
    rest = _flatten({k: v for k, v in summary.items() if k != "vehicles"})
    if rest:
        body = "".join(f"<tr><th>{html.escape(k)}</th><td>{_fmt(v)}</td></tr>"
                       for k, v in rest.items())
        parts.append(f"<table>{body}</table>")
    return "\n".join(parts) or "<p>No summary.json in this run.</p>"


def _events(rec: Recording) -> str:
    if not rec.events:
        return ""
    rows = "".join(f"<tr><td>{e.t:.2f}</td><td>{html.escape(e.level)}</td>"
                   f"<td>{html.escape(e.source)}</td><td>{html.escape(e.text)}</td></tr>"
                   for e in rec.events[:200])
    return (f"<h2>Events</h2><table><tr><th>t (s)</th><th>level</th><th>source</th>"
            f"<th>text</th></tr>{rows}</table>")


def _data_uri(png: Path) -> str:
    return "data:image/png;base64," + base64.b64encode(png.read_bytes()).decode("ascii")


def write_report(run_dir: Path) -> Path:
    rec = load_recording(run_dir)
    scenario = load_scenario(run_dir)
    summary = load_summary(run_dir)
    pngs = write_plots(rec, scenario, run_dir / "plots")
    name = html.escape(str(scenario.get("name") or summary.get("scenario") or run_dir.name))
    figures = "\n".join(
        f'<figure><img src="{_data_uri(p)}" alt="{p.stem}"><figcaption>'
        f"{TITLES.get(p.stem, p.stem)}</figcaption></figure>" for p in pngs)
    note = ("<p><b>The recording was not finished; it was read up to its last complete "
            "chunk.</b></p>" if rec.truncated else "")
    page = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>Shoal run {name}</title>
<style>body{{font-family:sans-serif;max-width:60em;margin:2em auto}}
table{{border-collapse:collapse;margin:1em 0}}td,th{{border:1px solid #ccc;padding:2px 8px}}
figure{{margin:1em 0}}img{{max-width:100%}}</style></head><body>
<h1>Shoal run: {name}</h1>
<p>{html.escape(str(scenario.get("description", "")))}</p>{note}
<h2>Summary</h2>
{summary_tables(summary)}
<h2>Figures</h2>
{figures}
{_events(rec)}
</body></html>
"""
    out = run_dir / "report.html"
    out.write_text(page)
    return out
