"""Measures the prose of a built Jupyter Book: words, long sentences, numbers written out in
sentences, and sentences that stand on more than one page.

    python scripts/book_metrics.py HTML_DIR [--max-words-outside-appendix N] [--fail-on-repeats]
                                            [--list-long]

Prose is what a reader reads as sentences: the text of paragraphs (<p>) and list items (<li>)
in a page's main content (article.bd-article, else <main>, else <body>). Everything else on
the page is not prose and is left out, because it is not read as sentences and would swamp
the counts: tables, code and cell outputs (<pre>, div.highlight, div.cell_input,
div.cell_output, div.output), figure captions (<figcaption>, div.caption, p.caption),
admonition titles, and the theme's navigation, sidebars, headers, footers, tables of contents
and prev/next links. A formula (span.math, div.math) reads as one word, so it becomes the
token "x"; numbers inside formulas are therefore not counted as numbers in prose.

A page is an appendix if its file name starts with "appendix" or its <h1> starts with
"Appendix"; its words are reported but left out of the total outside the appendix.

Exit status: 0; 1 with --fail-on-repeats if a sentence of 15 or more words stands on two or
more pages, or with --max-words-outside-appendix N if the prose outside the appendix is over
N words; 2 if HTML_DIR holds no pages.
"""
from __future__ import annotations

import argparse
import re
import sys
from dataclasses import dataclass, field
from html.parser import HTMLParser
from pathlib import Path

SKIP_PAGES = {"genindex", "search", "py-modindex", "404"}
EXCLUDED_TAGS = {"table", "pre", "figcaption", "nav", "header", "footer", "script", "style",
                 "noscript", "button", "form", "svg"}
EXCLUDED_CLASSES = {"highlight", "cell_input", "cell_output", "output", "caption",
                    "prev-next-area", "prev-next-footer", "toctree-wrapper", "headerlink",
                    "admonition-title"}
EXCLUDED_PREFIXES = ("bd-sidebar", "bd-toc", "bd-header")
VOID_TAGS = {"area", "base", "br", "col", "embed", "hr", "img", "input", "link", "meta",
             "source", "track", "wbr"}
# Words whose full stop does not end a sentence (compared lower-cased, without brackets).
ABBREVIATIONS = {"e.g.", "i.e.", "fig.", "figs.", "al.", "vs.", "cf.", "eq.", "eqs.", "sec.",
                 "ch.", "no.", "approx.", "resp.", "dr.", "mr.", "ms.", "ref."}
SENTENCE_END = re.compile(r"[.?!][\"'\u201d\u2019)\]]*\s+(?=[A-Z0-9\"'\u201c\u2018])")
NUMBER = re.compile(r"^[-+\u2212\u00b1~\u2248$]?\d+(?:,\d{3})*(?:\.\d+)?(?:[eE][-+\u2212]?\d+)?"
                    r"(?:[kKMB]|%|x|\u00d7)?$")
LONG, VERY_LONG, REPEAT_MIN = 40, 50, 15


@dataclass
class Page:
    """One page's measures: its name, title, prose sentences and whether it is an appendix."""
    name: str
    title: str
    sentences: list[str] = field(default_factory=list)

    @property
    def appendix(self) -> bool:
        return self.name.lower().startswith("appendix") or self.title.startswith("Appendix")

    @property
    def lengths(self) -> list[int]:
        return [len(words(s)) for s in self.sentences]

    @property
    def words(self) -> int:
        return sum(self.lengths)

    @property
    def numbers(self) -> int:
        return sum(is_number(w) for s in self.sentences for w in words(s))


class ProseParser(HTMLParser):
    """Collects the text of each innermost <p>/<li> inside the content root, outside the
    excluded regions, and the first <h1>'s text."""

    def __init__(self, root: tuple[str, str | None]):
        super().__init__(convert_charrefs=True)
        self.root = root  # (tag, class the root must carry, or None)
        self.stack: list[tuple[str, str]] = []  # (tag, role: root/skip/block/h1/"")
        self.blocks: list[str] = []
        self.buffers: list[list[str]] = []
        self.title: list[str] = []
        self.depth = {"root": 0, "skip": 0, "h1": 0}
        self.seen_h1 = False

    def handle_starttag(self, tag, attrs):
        classes = (dict(attrs).get("class") or "").split()
        if tag == "br":
            return self.handle_data(" ")
        if tag in VOID_TAGS:
            return
        role = ""
        if tag == self.root[0] and (self.root[1] is None or self.root[1] in classes):
            role = "root"
        elif self.depth["skip"]:
            role = ""
        elif "math" in classes and tag in ("span", "div"):
            self.handle_data(" x ")
            role = "skip"
        elif (tag in EXCLUDED_TAGS or EXCLUDED_CLASSES & set(classes)
              or any(c.startswith(EXCLUDED_PREFIXES) for c in classes)):
            role = "skip"
        elif self.depth["root"] and tag in ("p", "li"):
            role = "block"
            self.buffers.append([])
        elif self.depth["root"] and tag == "h1" and not self.seen_h1:
            role, self.seen_h1 = "h1", True
        self.stack.append((tag, role))
        if role in self.depth:
            self.depth[role] += 1

    def handle_endtag(self, tag):
        if tag not in (t for t, _ in self.stack):
            return
        while self.stack:
            open_tag, role = self.stack.pop()
            if role in self.depth:
                self.depth[role] -= 1
            if role == "block":
                text = " ".join("".join(self.buffers.pop()).split())
                if text:
                    self.blocks.append(text)
            if open_tag == tag:
                break

    def handle_data(self, data):
        if not self.depth["root"] or self.depth["skip"]:
            return
        if self.buffers:
            self.buffers[-1].append(data)
        if self.depth["h1"]:
            self.title.append(data)


def extract_prose(html: str) -> tuple[str, list[str]]:
    """The page's title (its first <h1> in the content, else <title>) and its prose blocks."""
    if re.search(r"<(?:article|div)\b[^>]*class=\"[^\"]*\bbd-article\b", html):
        root = ("article" if re.search(r"<article\b[^>]*\bbd-article\b", html) else "div",
                "bd-article")
    else:
        root = ("main", None) if re.search(r"<main\b", html) else ("body", None)
    parser = ProseParser(root)
    parser.feed(html)
    parser.close()
    title = " ".join("".join(parser.title).split())
    if not title:
        found = re.search(r"<title>(.*?)</title>", html, re.S | re.I)
        title = " ".join(found.group(1).split()) if found else ""
    return title, parser.blocks


def words(text: str) -> list[str]:
    """Whitespace-separated tokens that hold at least one letter or digit."""
    return [t for t in text.split() if re.search(r"[^\W_]", t)]


def is_number(token: str) -> bool:
    """Whether a token is a number as written in prose: 628, 0.01, 1,000, 10k, 60%, 1e-3."""
    return bool(NUMBER.match(token.strip("([{\"'\u201c\u2018").rstrip(")]}\"'\u201d\u2019.,;:!?")))


def split_sentences(text: str) -> list[str]:
    """Sentences of a block: split after . ? ! followed by space and a capital, digit or
    quote, except after an abbreviation (e.g., i.e., Fig., et al., vs.)."""
    sentences, start = [], 0
    for end in SENTENCE_END.finditer(text):
        last = text[start:end.start() + 1].split()[-1].lstrip("([\"'").lower()
        if last in ABBREVIATIONS:
            continue
        sentences.append(text[start:end.end()].strip())
        start = end.end()
    sentences.append(text[start:].strip())
    return [s for s in sentences if words(s)]


def read_page(name: str, html: str) -> Page:
    """A page's measures from its HTML."""
    title, blocks = extract_prose(html)
    return Page(name, title, [s for block in blocks for s in split_sentences(block)])


def read_book(html_dir: Path) -> list[Page]:
    """Every chapter page under html_dir, skipping indexes, search and the _static-like
    folders (any path part starting with "_" or ".")."""
    pages = []
    for path in sorted(html_dir.rglob("*.html")):
        rel = path.relative_to(html_dir)
        if any(p.startswith(("_", ".")) for p in rel.parts) or path.stem in SKIP_PAGES:
            continue
        pages.append(read_page(rel.with_suffix("").as_posix(), path.read_text(errors="replace")))
    return pages


def repeated_sentences(pages: list[Page], min_words: int = REPEAT_MIN) -> dict[str, list[str]]:
    """Each sentence of min_words or more words (whitespace and case normalised) that stands
    on two or more pages, with those pages."""
    where: dict[str, list[str]] = {}
    for page in pages:
        for sentence in page.sentences:
            if len(words(sentence)) >= min_words:
                key = " ".join(sentence.split()).lower()
                if page.name not in where.setdefault(key, []):
                    where[key].append(page.name)
    return {s: names for s, names in where.items() if len(names) > 1}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("html_dir", type=Path)
    parser.add_argument("--max-words-outside-appendix", type=int, default=None, metavar="N")
    parser.add_argument("--fail-on-repeats", action="store_true")
    parser.add_argument("--list-long", action="store_true",
                        help=f"print every sentence of more than {LONG} words, by page")
    args = parser.parse_args(argv)
    pages = read_book(args.html_dir) if args.html_dir.is_dir() else []
    if not pages:
        print(f"{args.html_dir}: no pages", file=sys.stderr)
        return 2
    width = max(len("total"), *(len(p.name) for p in pages))
    head = ("page", "words", f">{LONG}", f">{VERY_LONG}", "longest", "numbers")
    print(f"{head[0]:<{width}} " + " ".join(f"{h:>8}" for h in head[1:]))
    for p in pages:
        row = (p.words, sum(n > LONG for n in p.lengths), sum(n > VERY_LONG for n in p.lengths),
               max(p.lengths, default=0), p.numbers)
        print(f"{p.name:<{width}} " + " ".join(f"{v:>8}" for v in row)
              + ("  appendix" if p.appendix else ""))
    lengths = [n for p in pages for n in p.lengths]
    total = (sum(lengths), sum(n > LONG for n in lengths), sum(n > VERY_LONG for n in lengths),
             max(lengths, default=0), sum(p.numbers for p in pages))
    print(f"{'total':<{width}} " + " ".join(f"{v:>8}" for v in total))
    outside = sum(p.words for p in pages if not p.appendix)
    appendix = [p.name for p in pages if p.appendix]
    print(f"prose words outside the appendix: {outside}"
          f" (appendix pages: {', '.join(appendix) or 'none'})")
    if args.list_long:
        for p in pages:
            for sentence, n in zip(p.sentences, p.lengths):
                if n > LONG:
                    print(f"  [{p.name}, {n} words] {sentence}")
    repeats = repeated_sentences(pages)
    print(f"sentences of {REPEAT_MIN}+ words on two or more pages: {len(repeats) or 'none'}")
    for sentence, names in repeats.items():
        print(f"  [{', '.join(names)}] {sentence}")
    verdicts, failed = [], False
    if args.fail_on_repeats:
        failed |= bool(repeats)
        verdicts.append(f"repeats {'broken' if repeats else 'held'} ({len(repeats)} repeated)")
    if args.max_words_outside_appendix is not None:
        over = outside > args.max_words_outside_appendix
        failed |= over
        verdicts.append(f"words outside appendix {'broken' if over else 'held'} "
                        f"({outside} {'>' if over else '<='} {args.max_words_outside_appendix})")
    if verdicts:
        print(f"verdict: {'FAIL' if failed else 'PASS'}: " + "; ".join(verdicts))
    else:
        print("verdict: no limits set (report only)")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
