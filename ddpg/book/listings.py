"""The algorithms of the thesis beside the code that implements them: one table row per
line of pseudo-code, each linked to its function's source as this build imported it."""
from __future__ import annotations

from ddpg.experiments.registry import REPO_ROOT


def source_of(fn) -> tuple[str, int, str]:
    """(path relative to the repository, first line, source text) of a function, closures
    included (the agent's functions are closures over its config)."""
    import inspect
    import textwrap
    from pathlib import Path

    lines, start = inspect.getsourcelines(fn)
    path = Path(inspect.getsourcefile(fn)).resolve().relative_to(REPO_ROOT)
    return str(path), start, textwrap.dedent("".join(lines))


def algorithm_html(title: str, steps: list[tuple[str, str, object, str]]) -> str:
    """An HTML table of an algorithm, one row per line (numbers, pseudo-code, the function
    that implements it, a remark), each function linked to its source printed below."""
    import html

    rows, sources, seen = [], [], {}
    for number, code, fn, remark in steps:
        path, start, text = source_of(fn)
        # make_ddpg.<locals>.update -> ddpg.agents.ddpg.make_ddpg.update
        name = f"{fn.__module__}.{fn.__qualname__.replace('<locals>.', '')}"
        anchor = f"src-{title.split()[1].strip('()').lower()}-{name.replace('.', '-')}"
        if anchor not in seen:
            seen[anchor] = True
            sources.append(f'<p id="{anchor}"><code>{html.escape(name)}</code> '
                           f'({html.escape(path)}, line {start})</p>'
                           f'<pre class="listing">{html.escape(text)}</pre>')
        rows.append(f"<tr><td>{number}</td><td>{code}</td>"
                    f'<td><a href="#{anchor}"><code>{html.escape(name)}</code></a>'
                    f"<br><small>{html.escape(path)}:{start}</small></td><td>{remark}</td></tr>")
    table = ("<table><thead><tr><th>line</th><th>step</th><th>implemented by</th>"
             "<th>remark</th></tr></thead><tbody>" + "".join(rows) + "</tbody></table>")
    return (f"<p><b>{html.escape(title)}</b></p>{table}"
            "<p><i>The functions, as this build imported them:</i></p>" + "".join(sources))
