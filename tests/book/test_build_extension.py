"""The book's Sphinx extension (`ddpg.book.build`): a glued figure named "table-..." is
numbered, captioned and referenced as a table, and every other figure stays a figure. A
real Sphinx build of a two-figure page, as the book's build runs it."""
import textwrap

import pytest

sphinx_application = pytest.importorskip("sphinx.application")


def test_a_figure_named_as_a_table_is_numbered_and_referenced_as_a_table(tmp_path):
    source, out = tmp_path / "src", tmp_path / "out"
    source.mkdir()
    (source / "conf.py").write_text("extensions = ['ddpg.book.build']\nnumfig = True\n")
    (source / "index.rst").write_text(textwrap.dedent("""\
        Page
        ====

        See :numref:`table-demo` and :numref:`fig-demo`.

        .. figure:: a.png
           :name: table-demo

           A table pasted as a figure.

        .. figure:: b.png
           :name: fig-demo

           A figure.
        """))
    app = sphinx_application.Sphinx(str(source), str(source), str(out), str(tmp_path / "doctrees"),
                                    "html", status=None, warning=None, freshenv=True)
    app.build()
    html = (out / "index.html").read_text()
    assert '<span class="caption-number">Table 1 </span>' in html
    assert '<span class="caption-number">Fig. 1 </span>' in html
    assert '<span class="std std-numref">Table 1</span>' in html
    assert '<span class="std std-numref">Fig. 1</span>' in html
