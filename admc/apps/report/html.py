"""The page: its CSS, the helpers every section's HTML uses (numbers, tables, timing bars, the
claim / measured / verdict box, a figure) and the template that joins the sections."""

from __future__ import annotations

import html
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from .common import BUDGET_S

CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;max-width:1100px;margin:0 auto;
padding:0 1.2em 3em;color:#222;line-height:1.4}
h1{margin-bottom:.2em} h2{border-bottom:1px solid #ccc;padding-bottom:.2em;margin-top:2em}
header dl{display:grid;grid-template-columns:max-content 1fr;gap:.1em 1em;font-size:.9em}
header dt{font-weight:600} header dd{margin:0}
table{border-collapse:collapse;font-size:.85em;margin:.6em 0;display:block;overflow-x:auto;
max-width:100%}
table.claim,table.summary{display:table;width:100%}
table.summary td,table.summary th{text-align:left;vertical-align:top}
table.summary td:first-child{white-space:nowrap}
td,th,dd,li,p{overflow-wrap:break-word}
th,td{border:1px solid #ccc;padding:.2em .5em;text-align:right}
th{background:#f3f3f3} td:first-child,th:first-child{text-align:left}
table.claim{width:100%} table.claim td,table.claim th{text-align:left;vertical-align:top;width:33%}
td.v-holds{background:#dff0d8} td.v-partly{background:#fcefc7} td.v-fails{background:#f8d7d7}
span.v{display:inline-block;padding:0 .4em;border-radius:3px;font-weight:600}
span.v-holds{background:#dff0d8} span.v-partly{background:#fcefc7} span.v-fails{background:#f8d7d7}
img{max-width:100%;height:auto;box-sizing:border-box;border:1px solid #eee}
.bar{width:220px;height:.8em;background:#eee;display:inline-block}
.bar span{display:block;height:100%;background:#4a8}
.bar.over span{background:#c44}
.timing{background:#fff8e0;padding:.3em .6em;border-left:3px solid #e0b000;font-size:.9em}
table.bench{font-size:.8em} table.bench small{font-size:.85em}
table.bench td{white-space:nowrap} table.bench td,table.bench th{padding:.1em .35em}
table.bench th{text-align:center} table.bench tr.case th{text-align:left;background:#e6e6e6}
table.bench tr.admc td{background:#eef5fb}
nav a{margin-right:.8em} small{color:#555}
"""


def fmt(v: Any, digits: int = 3) -> str:
    """A table cell: floats to ``digits`` significant digits (NaN "—", +inf "never")."""
    if isinstance(v, float | np.floating):
        v = float(v)
        if math.isnan(v):
            return "—"
        if math.isinf(v):
            return "never" if v > 0 else "−∞"
        return f"{v:.{digits}g}"
    return html.escape(str(v))


def table(
    rows: list[dict[str, Any]], cols: Sequence[str], heads: Sequence[str] | None = None
) -> str:
    """The columns ``cols`` of ``rows`` as an HTML table, headed ``heads`` (default: ``cols``)."""
    head = "".join(f"<th>{html.escape(h)}</th>" for h in (heads or cols))
    body = "".join(
        "<tr>" + "".join(f"<td>{fmt(r.get(c, math.nan))}</td>" for c in cols) + "</tr>"
        for r in rows
    )
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def bar(seconds: float, budget: float = BUDGET_S) -> str:
    """A log-scale bar from 1 µs to the budget (full width = the budget)."""
    if not (math.isfinite(seconds) and seconds > 0):
        return ""
    frac = math.log10(max(seconds, 1e-6) / 1e-6) / math.log10(budget / 1e-6)
    cls = "bar over" if seconds > budget else "bar"
    return f'<div class="{cls}"><span style="width:{min(frac, 1.0) * 100:.1f}%"></span></div>'


#: The CSS class of each verdict level (green, amber, red).
LEVEL_CLASS = {"holds": "v-holds", "partly": "v-partly", "does not hold": "v-fails"}
#: The first column's heading by the verdict's kind.
KIND_HEAD = {"paper": "paper's claim", "target": "target (not the paper's)"}


def level_tag(level: str) -> str:
    """A verdict level as a coloured label."""
    return f'<span class="v {LEVEL_CLASS[level]}">{html.escape(level)}</span>'


def verdict_box(v: dict[str, str]) -> str:
    """A verdict (:func:`.common.verdict`) as the claim / measured / verdict table, the verdict
    cell coloured by its level (never by its wording)."""
    why = f"<br><small>{html.escape(v['why'])}</small>" if v.get("why") else ""
    head = KIND_HEAD[v["kind"]]
    return (
        f'<table class="claim"><tr><th>{head}</th><th>measured</th><th>verdict</th></tr>'
        f"<tr><td>{html.escape(v['claim'])}</td><td>{html.escape(v['measured'])}</td>"
        f'<td class="{LEVEL_CLASS[v["level"]]}">{html.escape(v["verdict"])}{why}</td></tr>'
        "</table>"
    )


def figure(src: str, alt: str) -> str:
    """A figure of the report (``src`` relative to index.html)."""
    return f"<p><img src='{src}' alt='{html.escape(alt)}'></p>"


def page(version: str, parts: Sequence[str]) -> str:
    """index.html: the head (title, inline CSS), then the sections' ``parts``, one a line."""
    head = [
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
        "<meta name='viewport' content='width=device-width,initial-scale=1'>",
        f"<title>admc report {html.escape(version)}</title><style>{CSS}</style></head><body>",
    ]
    return "\n".join([*head, *parts]) + "</body></html>\n"
