"""One HTML page per analysis: the runs, the metric table beside the paper, every figure.

    write_report('out/report.html', metric_sets, figure_paths, skipped)

The figures are referenced by relative path (they sit beside the page), so the folder can be
moved or zipped as a whole. No JavaScript, no external resources.
"""
from __future__ import annotations

import datetime as _dt
import html
import os
from pathlib import Path

from .figures import FIGURES
from .metrics import MetricSet, table_rows

_CSS = """
body { font-family: system-ui, sans-serif; margin: 2em auto; max-width: 1250px; color: #222; }
table { border-collapse: collapse; margin: 1em 0; font-size: 0.92em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: left; }
th { background: #f0f0f0; }
td.num { text-align: right; font-family: ui-monospace, monospace; }
td.ok { color: #176f2c; } td.above { color: #b00020; font-weight: bold; }
tr.na td { color: #888; }
figure { margin: 1.5em 0; } figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: 0.9em; color: #444; }
.warn { color: #8a5300; } code { background: #f5f5f5; padding: 0 0.2em; }
"""


def _e(text) -> str:
    return html.escape(str(text))


def render_report(sets: list[MetricSet], figures: dict[str, Path], skipped: dict[str, str],
                  base_dir: Path, title: str | None = None) -> str:
    """The HTML text; ``figures`` are referenced relative to ``base_dir``."""
    labels = [s.run_name for s in sets]
    title = title or ('Run analysis: ' + ' vs '.join(labels))
    out = ['<!DOCTYPE html>', '<html lang="en"><head><meta charset="utf-8">',
           f'<title>{_e(title)}</title><style>{_CSS}</style></head><body>',
           f'<h1>{_e(title)}</h1>',
           f'<p>Generated {_e(_dt.datetime.now().isoformat(timespec="seconds"))} by '
           f'<code>scripts/analyse</code>'
           + ('; numbers beside the paper (Robio 2018, figs. 5-13).</p>'
              if any(s.compare_with_paper for s in sets) else
              '; not the paper scenario: no comparison with the paper\'s numbers.</p>'),
           '<h2>Runs</h2><table><tr><th>label</th><th>bag</th><th>duration [s]</th>'
           '<th>complete</th><th>warnings</th></tr>']
    for s in sets:
        warn = '<br>'.join(_e(w) for w in s.warnings) or '-'
        out.append(f'<tr><td>{_e(s.run_name)}</td><td><code>{_e(s.bag)}</code></td>'
                   f'<td class="num">{s.duration_s:.3f}</td>'
                   f'<td>{"no: truncated, analysed what was readable" if s.truncated else "yes"}'
                   f'</td><td class="warn">{warn}</td></tr>')
    out.append('</table>')

    st = sets[0].settings
    out.append('<h2>Metrics</h2>')
    out.append(f'<p>ZMP_des = ({st.zmp_des[0]:g}, {st.zmp_des[1]:g}) m in base_link; '
               f'acceleration phases: |a_ref| &gt; {st.accel_threshold:g} m/s&sup2;; constant '
               f'velocity: |a_ref| below it and {st.settle_time:g} s away from acceleration '
               f'phases; peaks: |a_ref| &ge; {st.peak_fraction:g} &times; max. Errors are '
               f'against the plant\'s ground truth at equal stamps.</p>')
    header, rows = table_rows(sets)
    out.append('<table><tr>' + ''.join(f'<th>{_e(h)}</th>' for h in header) + '</tr>')
    keys = list(sets[0].metrics)
    for key, row in zip(keys, rows, strict=False):
        na = all(not s.metrics[key].available for s in sets if key in s.metrics)
        cells = [f'<td>{_e(row[0])}</td>', f'<td>{_e(row[1])}</td>']
        for s, cell in zip(sets, row[2:2 + len(sets)], strict=False):
            m = s.metrics.get(key)
            tip = f' title="{_e(m.reason)}"' if m is not None and not m.available else ''
            cells.append(f'<td class="num"{tip}>{_e(cell)}</td>')
        if len(row) > 2 + len(sets):         # the paper's columns (paper scenario only)
            cells.append(f'<td>{_e(row[-2])}</td>')
            verdict = row[-1]
            cls = 'above' if 'ABOVE' in verdict else ('ok' if verdict else '')
            cells.append(f'<td class="{cls}">{_e(verdict)}</td>')
        out.append(f'<tr class="{"na" if na else ""}">' + ''.join(cells) + '</tr>')
    out.append('</table>')
    notes = [(s.run_name, m) for s in sets for m in s if not m.available]
    if notes:
        out.append('<details><summary>Why some values are n/a</summary><ul>')
        out.extend(f'<li>{_e(r)}: <code>{_e(m.key)}</code>: {_e(m.reason)}</li>'
                   for r, m in notes)
        out.append('</ul></details>')

    out.append('<h2>Figures</h2>')
    if not figures and not skipped:
        out.append('<p>Figures were not drawn (<code>--no-figures</code>).</p>')
    for name, (_fn, caption) in FIGURES.items():
        if name in figures:
            rel = os.path.relpath(figures[name], base_dir)
            out.append(f'<figure id="{_e(name)}"><img src="{_e(Path(rel).as_posix())}" '
                       f'alt="{_e(caption)}"><figcaption>{_e(caption)}</figcaption></figure>')
        elif name in skipped:
            out.append(f'<p class="warn">{_e(name)}: not drawn: {_e(skipped[name])}</p>')
    out.append('</body></html>')
    return '\n'.join(out) + '\n'


def write_report(path: str | Path, sets: list[MetricSet], figures: dict[str, Path],
                 skipped: dict[str, str], title: str | None = None) -> Path:
    """Write the page to ``path`` (its folder is created); the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(render_report(sets, figures, skipped, path.parent, title), encoding='utf-8')
    return path
