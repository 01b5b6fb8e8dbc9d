"""Checks a built book reads offline and cleanly: every script, style and font it loads is
served with it (no CDN), no page shows import noise, no table is shown cut short, and,
given the build's log, no computed value is missing from its sentence. Exits 1 naming
each problem.

    python scripts/check_book.py [HTML_DIR] [--log BUILD_LOG]
                                             (default: _build/smoke/_build/html)

With DDPG_BOOK_PROFILE=smoke it also checks that the chapters with results say that
they were built to check the pipeline.
"""
from __future__ import annotations

import argparse
import os
import re
import sys
from pathlib import Path

# What pages must never print: notices of optional backends and display-less GLFW.
NOISE = ("Failed to import", "GLFWError", "DISPLAY environment variable")
# Assets a page loads (not the links a reader may follow).
ASSET = re.compile(r"""<(?:script|img|source)\b[^>]*\bsrc=["']([^"']+)["']|"""
                   r"""<link\b[^>]*\brel=["'](?:stylesheet|preload|modulepreload)["'][^>]*"""
                   r"""\bhref=["']([^"']+)["']""", re.I)
# What pandas puts in a table it cut short: a cell's text ending "..." (shortened at
# display.max_colwidth) and a cell of "..." alone (the rows or columns it hid).
CUT_CELL = re.compile(r"<t[dh][^>]*>([^<]*)\.\.\.</t[dh]>")
# What the build's log says when a value a chapter computed did not reach its page: the
# page shows the sentence with a gap, and the build still succeeds. By default nbclient
# waits 4 s after a cell ends for its outputs, then drops the rest of a cell's glued values
# and says so only in its log; the book's extension (ddpg/book/build.py) makes it wait and
# fail instead, and this check catches any other way a key goes missing.
MISSING_GLUE = re.compile(r"(\S+?\.md):(\d+): WARNING: No key '([^']+)' found in glue data")
SMOKE_PAGES = ("evaluation.html", "summary.html")
SMOKE_NOTICE = "checks that the pipeline runs end to end"


def problems(html_dir: Path, smoke: bool) -> list[str]:
    found = []
    pages = sorted(html_dir.glob("*.html"))
    if not pages:
        return [f"{html_dir}: no pages"]
    for page in pages:
        text = page.read_text(errors="replace")
        for match in ASSET.finditer(text):
            url = match.group(1) or match.group(2)
            if re.match(r"^(https?:)?//", url):
                found.append(f"{page.name}: loads {url} from the network")
        for noise in NOISE:
            if noise in text:
                found.append(f"{page.name}: shows {noise!r}")
        for kept in CUT_CELL.findall(text):
            what = f"a cell cut at {kept.strip()!r}" if kept.strip() else "rows or columns hidden"
            found.append(f"{page.name}: a table cut short by pandas, {what} (the chapter "
                         "should call ddpg.book.tables.show_tables_whole)")
        # A page with formulas must load MathJax, and the copy served with the book.
        if 'class="math' in text and not re.search(r'<script[^>]*src="_static/mathjax/', text):
            found.append(f"{page.name}: has formulas but does not load the MathJax copy "
                         "served with the book")
    if not (html_dir / "_static" / "mathjax" / "tex-chtml.js").exists():
        found.append(f"{html_dir}/_static/mathjax/tex-chtml.js: missing (sphinx-mathjax-offline)")
    if smoke:
        for name in SMOKE_PAGES:
            page = html_dir / name
            if page.exists() and SMOKE_NOTICE not in page.read_text(errors="replace"):
                found.append(f"{name}: built on the smoke profile without saying so")
    return found


def log_problems(log: str) -> list[str]:
    """What a build's log says is missing from its pages: each glued value a page asked for
    and did not get."""
    log = re.sub(r"\x1b\[[0-9;]*m", "", log)  # the terminal's colours
    return [f"{Path(source).name}:{line}: the computed value {key!r} is missing from the page "
            "(its cell's output was lost or never glued)"
            for source, line, key in MISSING_GLUE.findall(log)]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("html_dir", nargs="?", type=Path, default=Path("_build/smoke/_build/html"))
    parser.add_argument("--log", type=Path, default=None, help="the build's log, to read too")
    args = parser.parse_args()
    if args.log is not None and not args.log.is_file():
        parser.error(f"--log: no such file {str(args.log)!r}")
    html_dir = args.html_dir
    found = problems(html_dir, os.environ.get("DDPG_BOOK_PROFILE") == "smoke")
    if args.log is not None:
        found += log_problems(args.log.read_text(errors="replace"))
    for problem in found:
        print(problem, file=sys.stderr)
    print(f"{html_dir}: {len(found)} problems")
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main())
