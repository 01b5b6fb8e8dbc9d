"""A Sphinx extension of the book's build (`_config.yml`, `extra_extensions`): the notebook
client that runs each chapter waits long enough for a cell's outputs, and fails the build
where it would otherwise drop them; and a glued table is numbered as a table.

After a cell has run, nbclient waits 4 s for the outputs still on their way and then goes
on without them, saying so only in its log. A chapter's first cell glues some hundred
values; on a machine busy training, a page build lost every value after the first 126
and built with gaps. jupyter-book's configuration cannot reach these two settings of the
client; jupyter-cache's `single_nb_execution`, which myst-nb runs each chapter with (its
"cache" and "force" modes), passes extra keywords on to the client, so they are added there.
"""
from __future__ import annotations

import functools

from docutils import nodes
from sphinx.transforms import SphinxTransform

IOPUB_WAIT_S = 120  # per cell, after it ends; a loaded machine takes seconds, not minutes
CLIENT_SETTINGS = {"iopub_timeout": IOPUB_WAIT_S, "raise_on_iopub_timeout": True}


def patient(execute):
    """`single_nb_execution` with the client settings above (a caller's own win)."""
    if getattr(execute, "client_settings", None) == CLIENT_SETTINGS:
        return execute  # set up already: a second Sphinx app in one process

    @functools.wraps(execute)
    def run(*args, **kwargs):
        return execute(*args, **{**CLIENT_SETTINGS, **kwargs})
    run.client_settings = CLIENT_SETTINGS
    return run


# A glued output can only be pasted as a figure (myst-nb's `glue:figure`), so a table would
# be numbered "Fig. 12" beside the thesis's own figure numbers. A figure whose name starts
# with this becomes a `table_figure`: the same node, drawn the same way, numbered and
# referenced ({numref}) as a table.
TABLE_PREFIX = "table-"


class table_figure(nodes.figure):  # noqa: N801 (docutils names node classes in lower case)
    """A pasted figure that holds a table: Sphinx numbers it among the tables."""


class NumberGluedTablesAsTables(SphinxTransform):
    """Turn each figure named `TABLE_PREFIX`... into a `table_figure`, before Sphinx numbers
    the figures and tables (after every document is read)."""

    default_priority = 500

    def apply(self, **kwargs) -> None:
        for figure in list(self.document.findall(nodes.figure)):
            if type(figure) is nodes.figure and any(
                    name.startswith(TABLE_PREFIX) for name in figure["names"]):
                table = table_figure(figure.rawsource, *figure.children, **figure.attributes)
                table.source, table.line = figure.source, figure.line
                figure.replace_self(table)
                # The document's map from ids to nodes must name the new node, or a
                # {numref} to it finds the old one, which is no longer in the tree.
                for node_id in table["ids"]:
                    self.document.ids[node_id] = table


def setup(app):
    from myst_nb.core.execute import cache, direct
    from sphinx.writers.html5 import HTML5Translator

    for module in (cache, direct):
        module.single_nb_execution = patient(module.single_nb_execution)
    app.add_enumerable_node(table_figure, "table",
                            html=(HTML5Translator.visit_figure, HTML5Translator.depart_figure))
    app.add_transform(NumberGluedTablesAsTables)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
