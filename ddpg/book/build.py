"""A Sphinx extension of the book's build (`_config.yml`, `extra_extensions`): the notebook
client that runs each chapter waits long enough for a cell's outputs, and fails the build
where it would otherwise drop them.

After a cell has run, nbclient waits 4 s for the outputs still on their way and then goes
on without them, saying so only in its log. A chapter's first cell glues some hundred
values; on a machine busy training, a page build lost every value after the first 126
and built with gaps. jupyter-book's configuration cannot reach these two settings of the
client; jupyter-cache's `single_nb_execution`, which myst-nb runs each chapter with (its
"cache" and "force" modes), passes extra keywords on to the client, so they are added there.
"""
from __future__ import annotations

import functools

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


def setup(app):
    from myst_nb.core.execute import cache, direct

    for module in (cache, direct):
        module.single_nb_execution = patient(module.single_nb_execution)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
