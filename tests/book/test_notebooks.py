"""Every chapter of the book runs top to bottom as a notebook, the way JupyterLab opens it
(jupytext reads the MyST Markdown, a kernel executes it), on the smoke profile.

Opt-in with --run-notebooks: the chapters load the smoke results that `make book-smoke`
stores, so CI runs this after the book (`make notebooks-smoke`); on a fresh clone the first
chapter would train every smoke run itself.
"""
import os
import re
from pathlib import Path

import pytest

BOOK = Path(__file__).parents[2] / "book"
CHAPTERS = re.findall(r"(?:file|root): (\w+)", (BOOK / "_toc.yml").read_text())


@pytest.mark.notebooks
@pytest.mark.parametrize("chapter", CHAPTERS)
def test_the_chapter_runs_as_a_notebook_on_the_smoke_profile(chapter, monkeypatch):
    import jupytext
    from nbclient import NotebookClient

    monkeypatch.setenv("DDPG_BOOK_PROFILE", "smoke")
    monkeypatch.setenv("MUJOCO_GL", os.environ.get("MUJOCO_GL", "egl"))
    notebook = jupytext.read(BOOK / f"{chapter}.md")
    # The kernel the build uses; the cells run from book/, as in the build and in JupyterLab.
    client = NotebookClient(notebook, timeout=1200, kernel_name="python3",
                            resources={"metadata": {"path": str(BOOK)}})
    client.execute()
    errors = [output for cell in notebook.cells if cell.cell_type == "code"
              for output in cell.get("outputs", []) if output.get("output_type") == "error"]
    assert not errors, errors
    # A chapter that computes nothing would pass trivially: each runs code of its own.
    assert any(cell.cell_type == "code" for cell in notebook.cells), chapter
