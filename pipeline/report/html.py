"""A self-contained HTML page: sections of text, tables and base64 PNG figures.

The page checks itself on load: a script lists every <img> that did not
decode (``naturalWidth == 0``) into ``<div id="load-check">`` so a headless
browser can verify the report (tests/test_report.py).
"""

from __future__ import annotations

import base64
import html
import math
from typing import Iterable

import pandas as pd

CSS = """
body{font-family:system-ui,Helvetica,Arial,sans-serif;margin:1.5em auto;max-width:1150px;color:#222;
     line-height:1.35;padding:0 1em}
h1{font-size:1.5em}h2{font-size:1.2em;border-bottom:1px solid #ccc;margin-top:1.6em}h3{font-size:1.0em}
table{border-collapse:collapse;font-size:0.8em;margin:0.5em 0}
td,th{border:1px solid #ccc;padding:2px 6px;text-align:right}th{background:#f2f2f2}
td.t,th.t{text-align:left}
.card{border:1px solid #bbb;border-radius:6px;padding:0.6em 1em;margin:1em 0;background:#fcfcfc}
.bad{color:#b00020;font-weight:bold}.ok{color:#116611}.note{color:#555;font-size:0.85em}
img{max-width:100%;height:auto;display:block;margin:0.4em 0}
.row{display:flex;flex-wrap:wrap;gap:1em;align-items:flex-start}
"""

SCRIPT = """
window.addEventListener('load', function () {
  var imgs = document.images, broken = [];
  for (var i = 0; i < imgs.length; i++) {
    if (!(imgs[i].complete && imgs[i].naturalWidth > 0)) broken.push(imgs[i].alt || ('#' + i));
  }
  var d = document.createElement('div');
  d.id = 'load-check';
  d.setAttribute('data-images', String(imgs.length));
  d.setAttribute('data-broken', String(broken.length));
  d.textContent = 'images: ' + imgs.length + ', broken: ' + broken.length +
                  (broken.length ? ' (' + broken.join(', ') + ')' : '');
  d.className = 'note';
  document.body.appendChild(d);
});
"""


def esc(s) -> str:
    return html.escape("" if s is None else str(s))


def img(png: bytes, alt: str) -> str:
    """An <img> with the PNG inline as base64."""
    b64 = base64.b64encode(png).decode("ascii")
    return f'<img alt="{esc(alt)}" src="data:image/png;base64,{b64}">'


def fmt(v, digits: int = 4) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        if not math.isfinite(v):
            return ""
        return f"{v:.{digits}g}"
    return str(v)


def table(df: pd.DataFrame, digits: int = 4, status_col: str | None = None) -> str:
    """A DataFrame as an HTML table (text columns left-aligned, bad status in red)."""
    heads = "".join(f'<th class="t">{esc(c)}</th>' for c in df.columns)
    body = []
    for _, r in df.iterrows():
        cells = []
        for c in df.columns:
            v = r[c]
            if isinstance(v, float) and math.isnan(v):
                v = None
            cls = "t" if isinstance(v, str) or v is None else ""
            if c == status_col and v not in (None, "ok"):
                cls += " bad"
            cells.append(f'<td class="{cls.strip()}">{esc(fmt(v, digits))}</td>')
        body.append("<tr>" + "".join(cells) + "</tr>")
    return f"<div style=\"overflow-x:auto\"><table><tr>{heads}</tr>{''.join(body)}</table></div>"


def page(title: str, sections: Iterable[str]) -> str:
    """The whole document."""
    return ("<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
            f"<title>{esc(title)}</title><style>{CSS}</style><script>{SCRIPT}</script></head><body>"
            f"<h1>{esc(title)}</h1>" + "\n".join(sections) + "</body></html>")
