"""``runs/<run>/index.html``: the results table, what the run's numbers are worth, and every
plot, in one page a browser opens from the folder (relative links, no script, no network)."""

import html
import os

_STYLE = """body{font-family:sans-serif;margin:1.5em;max-width:1400px}
table{border-collapse:collapse;margin:0.5em 0}th,td{border:1px solid #bbb;padding:3px 8px;
text-align:right}th{background:#eee}td:first-child,th:first-child{text-align:left}
.bad{color:#b00000;font-weight:bold}figure{margin:1em 0}img{max-width:100%}
code{font-size:90%}"""


def _table(head, rows):
    out = ['<table>', '<tr>' + ''.join(f'<th>{html.escape(h)}</th>' for h in head) + '</tr>']
    out += ['<tr>' + ''.join(f'<td>{html.escape(x)}</td>' for x in row) + '</tr>'
            for row in rows]
    return '\n'.join(out + ['</table>'])


def _items(lines, cls=''):
    if not lines:
        return ''
    attr = f' class="{cls}"' if cls else ''
    return '<ul>' + ''.join(f'<li{attr}>{html.escape(x)}</li>' for x in lines) + '</ul>\n'


def index_html(title, description, results, notes, quality, plots, links=()):
    """The page's text.

    Parameters
    ----------
    title, description : str
    results : list of ControllerResult
    notes : list of str
        The table's notes.
    quality : dict
        :func:`~robot_control_py.launcher.results.run_quality`'s.
    plots : list of str
        Plot file names, relative to the page.
    links : list of str
        Other files of the folder to link (results.md, recording.mcap...).
    """
    from robot_control_py import results as res
    parts = [f'<!DOCTYPE html>\n<html><head><meta charset="utf-8">'
             f'<title>{html.escape(title)}</title><style>{_STYLE}</style></head><body>',
             f'<h1>{html.escape(title)}</h1>', f'<p>{html.escape(description)}</p>']
    if results:
        parts.append(_table(*res.table_rows(results)))
    else:
        parts.append('<p>no controller was active long enough to measure anything</p>')
    bad = [x for x in quality['table_lines'] if 'INCOMPLETE' in x or 'NOT' in x]
    parts.append(_items([x for x in quality['table_lines'] if x not in bad] + list(notes)))
    parts.append(_items(bad, 'bad'))
    if quality['realtime_lines']:
        parts.append('<h2>Real time</h2>' + _items(quality['realtime_lines']))
    if quality['recording_lines']:
        parts.append('<h2>Recording</h2>' + _items(quality['recording_lines']))
    if quality['warning_lines']:
        parts.append('<h2>Warnings in logs/ (count per message)</h2>'
                     + _items(quality['warning_lines']))
    if links:
        parts.append('<p>' + ' &middot; '.join(
            f'<a href="{html.escape(x)}">{html.escape(x)}</a>' for x in links) + '</p>')
    parts.append('<h2>Plots</h2>')
    for p in plots:
        name = html.escape(p)
        parts.append(f'<figure><a href="{name}"><img src="{name}" alt="{name}"></a>'
                     f'<figcaption>{name}</figcaption></figure>')
    parts.append('</body></html>\n')
    return '\n'.join(x for x in parts if x)


def write_index(path, title, run, results, notes, quality, plot_paths):
    """Write :func:`index_html` for a launcher run to ``path``; returns the path."""
    folder = os.path.dirname(path)
    plots = [os.path.relpath(p, folder) for p in plot_paths]
    links = [x for x in ('results.md', 'results.json', 'recording.mcap', 'run.json', 'logs')
             if os.path.exists(os.path.join(folder, x))]
    with open(path, 'w') as f:
        f.write(index_html(title, run.plan.scenario.description, results, notes, quality,
                           plots, links))
    return path
