"""The report's HTML page: the runs, their metrics table and the figures, in one file.

One self-contained ``index.html`` (a Jinja2 template, autoescaped) that refers to the figures
as relative PNG files next to it, so the directory can be copied, zipped or served as it is.
Figures that could not be drawn are listed with the reason.
"""

from __future__ import annotations

import datetime as _dt
import math
from collections.abc import Sequence
from pathlib import Path

import jinja2

from ppcdm_ctrl.tools.analysis.figures import FigureResult
from ppcdm_ctrl.tools.analysis.run_model import RunData

# metric key -> row label, in the table's order; other keys follow under their own names
METRIC_ROWS: tuple[tuple[str, str], ...] = (
    ("duration_s", "duration [s]"),
    ("samples", "samples"),
    ("theta_x_range_deg", "θx range [deg]"),
    ("theta_x_pp_deg", "θx peak-to-peak [deg]"),
    ("theta_x_rms_deg", "θx RMS [deg]"),
    ("theta_y_range_deg", "θy range [deg]"),
    ("theta_y_pp_deg", "θy peak-to-peak [deg]"),
    ("theta_y_rms_deg", "θy RMS [deg]"),
    ("x_deck_range_cm", "payload x_d range [cm]"),
    ("y_deck_range_cm", "payload y_d range [cm]"),
    ("swing_space_cm2", "swing space S = π/4·Δx·Δy [cm²]"),
    ("eta_theta_x", "η θx, p-p reduction (eq. 53) [%]"),
    ("eta_theta_y", "η θy, p-p reduction (eq. 54) [%]"),
    ("eta_space", "η swing space (eq. 55) [%]"),
    ("cable_tension_min_n", "min anti-swing cable tension [N]"),
    ("cable_tension_max_n", "max anti-swing cable tension [N]"),
    ("slack_events", "anti-swing cable slack events"),
    ("lift_tension_range_n", "lifting-cable tension range [N]"),
    ("lift_tension_over_weight_max", "max lifting-cable tension / weight"),
    ("lifting_cable_slack", "lifting cable slack (run outside the model)"),
    ("L1_range_m", "cable I length [m]"),
    ("L2_range_m", "cable II length [m]"),
    ("L3_range_m", "cable III length [m]"),
    ("L1_rate_range_m_s", "cable I speed [m/s]"),
    ("L2_rate_range_m_s", "cable II speed [m/s]"),
    ("L3_rate_range_m_s", "cable III speed [m/s]"),
    ("roll_range_deg", "roll range [deg]"),
    ("pitch_range_deg", "pitch range [deg]"),
    ("supervisor_states", "supervisor states seen"),
    ("supervisor_state_end", "supervisor state at the end"),
    ("time_active_s", "time in ACTIVE [s]"),
    ("active_theta_x_pp_deg", "ACTIVE only: θx peak-to-peak [deg]"),
    ("active_theta_y_pp_deg", "ACTIVE only: θy peak-to-peak [deg]"),
    ("active_theta_x_rms_deg", "ACTIVE only: θx RMS [deg]"),
    ("active_theta_y_rms_deg", "ACTIVE only: θy RMS [deg]"),
    ("active_swing_space_cm2", "ACTIVE only: swing space [cm²]"),
    ("active_cable_tension_min_n", "ACTIVE only: min cable tension [N]"),
    ("active_cable_tension_max_n", "ACTIVE only: max cable tension [N]"),
    ("active_lift_tension_over_weight_max", "ACTIVE only: max lifting tension / weight"),
    ("latency_max_ms", "max tick latency [ms]"),
    ("compute_max_ms", "max tick compute time [ms]"),
    ("controller_counts", "controller counters"),
    ("realtime_factor", "simulated speed [x real time]"),
    ("max_constraint_error_m", "max lifting-cable constraint error [m]"),
)
NOT_IN_TABLE = {"transitions"}  # listed under the run instead
# ACTIVE-window figures the table leaves out (ranges: the whole-run rows show them)
NOT_IN_TABLE |= {f"active_{k}" for k in ("theta_x_range_deg", "theta_y_range_deg")}
NOT_IN_TABLE |= {f"active_{k}" for k in ("x_deck_range_cm", "y_deck_range_cm")}
NOT_IN_TABLE |= {"active_lift_tension_range_n"}

TEMPLATE = """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>{{ title }}</title>
<style>
 body { font-family: sans-serif; margin: 1.5em auto; max-width: 72em; padding: 0 1em;
        color: #222; line-height: 1.4; }
 table { border-collapse: collapse; margin: 0.5em 0 1.5em; }
 th, td { border: 1px solid #bbb; padding: 0.2em 0.6em; vertical-align: top; }
 td.num { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
 th { background: #eee; text-align: left; }
 figure { margin: 1em 0 2em; }
 figure img { max-width: 100%; border: 1px solid #ddd; }
 figcaption { font-size: 0.95em; }
 .note { color: #555; font-size: 0.9em; }
 .omitted { color: #8a4b00; }
</style>
</head>
<body>
<h1>{{ title }}</h1>
<p class="note">Written by <code>ppcdm report</code> on {{ when }} from {{ runs|length }}
run{{ "s" if runs|length != 1 }}. Angles in degrees, lengths in m (payload path in cm),
forces in N; time from each run's first sample.</p>

<h2>Runs</h2>
<table>
<tr><th>run</th><th>kind</th><th>file</th><th>details</th><th>notes</th></tr>
{% for r in runs %}
<tr>
 <td>{{ r.label }}</td>
 <td>{{ "ppcdm sim" if r.kind == "sim" else "recording" }}</td>
 <td><code>{{ r.path }}</code></td>
 <td>{% for k, v in r.details.items() %}{{ k }}: {{ v }}<br>{% endfor %}
     {{ "%d samples, %.3f s"|format(r.t_s|length, r.duration) }}</td>
 <td>{% if r.notes or r.transitions %}<ul>
   {% for n in r.notes %}<li>{{ n }}</li>{% endfor %}
   {% for n in r.transitions %}<li>transition {{ n }}</li>{% endfor %}
 </ul>{% endif %}</td>
</tr>
{% endfor %}
</table>

<h2>Metrics</h2>
<p class="note">Eqs. 53-55: reductions η are of peak-to-peak ranges against the run without
PP-PCDM; swing space is the area of the ellipse inscribed in the payload path's bounding box.
{% for r in runs %}{{ r.label }}: {{ r.metrics_source }}.
{% endfor %}</p>
<table>
<tr><th>metric</th>{% for r in runs %}<th>{{ r.label }}</th>{% endfor %}</tr>
{% for label, cells in metric_rows %}
<tr><td>{{ label }}</td>{% for c in cells %}<td class="num">{{ c }}</td>{% endfor %}</tr>
{% endfor %}
</table>

<h2>Figures</h2>
{% for f in figures if f.file %}
<figure id="{{ f.name }}">
 <h3>{{ f.title }}</h3>
 <img src="{{ f.file }}" alt="{{ f.title }}">
 <figcaption>{{ f.caption }}
 {% if f.notes or f.left_out %}<ul class="note">
 {% for n in f.left_out %}<li class="omitted">{{ n }}: left out of this figure</li>{% endfor %}
 {% for n in f.notes %}<li>{{ n }}</li>{% endfor %}
 </ul>{% endif %}</figcaption>
</figure>
{% endfor %}

<h2>Figures not drawn</h2>
{% if omitted %}
<ul>
{% for f in omitted %}<li class="omitted"><b>{{ f.title }}</b> ({{ f.name }}.png): not drawn:
  {{ f.omitted }}</li>{% endfor %}
</ul>
{% else %}
<p>None: every figure was drawn.</p>
{% endif %}
{% if left_out %}
<p>Runs left out of a drawn figure:</p>
<ul>
{% for f in left_out %}{% for n in f.left_out %}<li class="omitted"><b>{{ f.title }}</b>:
  {{ n }}</li>{% endfor %}{% endfor %}
</ul>
{% endif %}
</body>
</html>
"""


def format_number(v: float) -> str:
    """Two decimals from 1 up, three significant digits below (small controlled swings)."""
    if not math.isfinite(v):
        return "-"
    if v == 0:
        return "0"
    return f"{v:.2f}" if abs(v) >= 1 else f"{v:.3g}"


def format_value(key: str, v: object) -> str:
    """One cell of the metrics table (``-`` for a metric the run does not have)."""
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return f"{100.0 * v:.2f}" if key.startswith("eta_") else format_number(v)
    if isinstance(v, list | tuple):
        if len(v) == 2 and all(isinstance(x, int | float) for x in v):
            return f"[{format_number(float(v[0]))}, {format_number(float(v[1]))}]"
        return ", ".join(str(x) for x in v)
    if isinstance(v, dict):
        return ", ".join(f"{k} {val}" for k, val in v.items())
    return str(v)


def metric_rows(runs: Sequence[RunData]) -> list[tuple[str, list[str]]]:
    """(label, one cell per run) for every metric any run has, known ones first."""
    keys = [k for k, _ in METRIC_ROWS]
    labels = dict(METRIC_ROWS)
    extra = sorted({k for r in runs for k in r.metrics} - set(keys) - NOT_IN_TABLE)
    rows = []
    for key in (*keys, *extra):
        if not any(key in r.metrics for r in runs):
            continue
        rows.append((labels.get(key, key), [format_value(key, r.metrics.get(key)) for r in runs]))
    return rows


class _RunView:
    """What the template shows of one run."""

    def __init__(self, run: RunData) -> None:
        self.label = run.label
        self.kind = run.kind
        self.path = run.path
        self.details = run.details
        self.notes = run.notes
        self.t_s = run.t_s
        self.duration = float(run.t_s[-1] - run.t_s[0]) if len(run.t_s) else 0.0
        self.metrics_source = run.metrics_source
        tr = run.metrics.get("transitions")
        self.transitions = [str(x) for x in tr] if isinstance(tr, list) else []


def render_page(title: str, runs: Sequence[RunData], figures: Sequence[FigureResult]) -> str:
    """The page as text."""
    env = jinja2.Environment(autoescape=True, trim_blocks=True, lstrip_blocks=True)
    return env.from_string(TEMPLATE).render(
        title=title,
        when=_dt.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M %Z"),
        runs=[_RunView(r) for r in runs],
        metric_rows=metric_rows(runs),
        figures=list(figures),
        omitted=[f for f in figures if not f.file],
        left_out=[f for f in figures if f.file and f.left_out],
    )


def write_page(
    out_dir: str | Path, title: str, runs: Sequence[RunData], figures: Sequence[FigureResult]
) -> Path:
    """Write ``index.html`` into *out_dir*; returns its path."""
    path = Path(out_dir) / "index.html"
    path.write_text(render_page(title, runs, figures), encoding="utf-8")
    return path
