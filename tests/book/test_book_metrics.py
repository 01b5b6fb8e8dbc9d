"""scripts/book_metrics.py on small hand-made pages shaped like jupyter-book 1.x's HTML."""
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "scripts"))
import book_metrics  # noqa: E402
from book_metrics import words  # noqa: E402

# What the theme puts around the content, each with a word that must never be counted.
SKELETON = """<!DOCTYPE html><html><head><title>{title} - The book</title></head><body>
<div class="bd-sidebar-primary bd-sidebar"><nav><ul><li><p>navwordzz intro</p></li></ul></nav>
<p>sidebarwordzz paragraph.</p></div>
<main id="main-content" class="bd-main"><div class="bd-content"><div class="bd-article-container">
<div class="bd-header-article"><p>headerwordzz buttons.</p></div>
<article class="bd-article" role="main"><section>
<h1>{title}<a class="headerlink" href="#x" title="Link">#</a></h1>
{body}
</section></article>
<footer class="prev-next-footer"><div class="prev-next-area"><p>footerwordzz next.</p></div></footer>
</div><div class="bd-sidebar-secondary bd-toc"><ul><li>tocwordzz section</li></ul></div>
</div></main><p>outsidewordzz of main.</p></body></html>"""

# Everything on a page that is not prose, each with words that must not be counted.
NOT_PROSE = """
<table><thead><tr><th>tablewordzz</th></tr></thead><tbody><tr><td><p>tablewordzz 1,000</p></td></tr></tbody></table>
<div class="cell docutils container"><div class="cell_input docutils container">
<div class="highlight-ipython3 notranslate"><div class="highlight"><pre><span>codewordzz</span> = 628</pre></div></div></div>
<div class="cell_output docutils container"><div class="output text_plain"><pre>outputwordzz 42</pre></div></div></div>
<figure class="align-default"><img src="_images/a.png" alt="a"><figcaption><p><span class="caption-number">Fig. 1 </span>captionwordzz 60%.</p></figcaption></figure>
<p class="caption">captionwordzz too.</p>
<div class="admonition note"><p class="admonition-title">Note</p><p>Kept note words.</p></div>
<div class="toctree-wrapper compound"><ul><li><a href="x.html">tocwordzz</a></li></ul></div>
<div class="math notranslate nohighlight">\\[ y = 0.99 \\]</div>
"""

LONG45 = "The critic " + "really " * 42 + "learns."  # 45 words
LONG51 = "The actor " + "slowly " * 48 + "improves."  # 51 words
REPEATED15 = "The replay buffer stores every transition so that the critic can learn from old experience."
REPEATED14 = "The target networks move slowly so that the learning targets stay still over time."
SHORT10 = "Both pages also say this short sentence of ten words."
NUMBERS = "It ran 628 episodes over 1,000 steps with 10k samples and 60% success (0.01 noise)."
NO_SPLIT = ("We set the rate to 0.01 for all runs, e.g. Pendulum uses a batch of 64 as in Fig. 3 "
            "of Lillicrap et al. 2016 vs. 5.3 in the draft.")


def page(title: str, body: str) -> str:
    return SKELETON.format(title=title, body=body)


def paragraphs(*texts: str) -> str:
    return "\n".join(f"<p>{t}</p>" for t in texts)


def test_the_sentences_used_below_have_the_lengths_they_claim():
    assert [len(words(s)) for s in (LONG45, LONG51, REPEATED15, REPEATED14, SHORT10)] == [
        45, 51, 15, 14, 10]
    assert words("a - b -- 3 , ( x )") == ["a", "b", "3", "x"]


def test_prose_is_paragraphs_and_list_items_of_the_article_only():
    body = (paragraphs("Alpha beta gamma.")
            + "<ul><li>Delta epsilon.</li><li><p>Zeta <em>eta</em>.</p></li></ul>"
            + '<p>The loss <span class="math notranslate nohighlight">\\(L = 0.5\\,x^2 + 628\\)</span> falls.</p>'
            + NOT_PROSE)
    title, blocks = book_metrics.extract_prose(page("Introduction", body))
    assert title == "Introduction"
    assert blocks == ["Alpha beta gamma.", "Delta epsilon.", "Zeta eta.", "The loss x falls.",
                      "Kept note words."]
    measured = book_metrics.read_page("intro", page("Introduction", body))
    assert measured.words == 3 + 2 + 2 + 4 + 3
    assert measured.numbers == 0  # 628 and 0.5 sit in the formula, 1,000 and 60% in a table/caption
    assert not measured.appendix


def test_prose_falls_back_to_main_then_body():
    main_only = ('<html><body><div class="bd-sidebar-primary"><p>Nav words here.</p></div>'
                 "<main><p>Three four five.</p></main><p>Outside the main.</p></body></html>")
    assert book_metrics.extract_prose(main_only)[1] == ["Three four five."]
    body_only = "<html><head><title>Plain</title></head><body><p>One two.</p><pre>no</pre></body></html>"
    assert book_metrics.extract_prose(body_only) == ("Plain", ["One two."])


def test_sentences_split_at_ends_but_not_at_decimals_or_abbreviations():
    assert book_metrics.split_sentences("One. Two? Three! 4 is next. \"Quoted\" too.") == [
        "One.", "Two?", "Three!", "4 is next.", "\"Quoted\" too."]
    assert book_metrics.split_sentences(NO_SPLIT + " Then training starts.") == [
        NO_SPLIT, "Then training starts."]
    assert book_metrics.split_sentences("See i.e. Walker vs. Hopper. Done.") == [
        "See i.e. Walker vs. Hopper.", "Done."]


def test_numbers_in_prose():
    for token in ("628", "0.01", "1,000", "10k", "60%", "(0.01)", "64,", "1e-3"):
        assert book_metrics.is_number(token), token
    for token in ("x", "v1", "Fig.", "DDPG", "1,00", "a1b"):
        assert not book_metrics.is_number(token), token
    assert book_metrics.read_page("p", page("P", paragraphs(NUMBERS))).numbers == 5


def test_long_sentences_are_counted_at_40_and_50_words():
    intro = book_metrics.read_page("intro", page("Intro", paragraphs(LONG45 + " Short one.")))
    assert intro.lengths == [45, 2]
    assert sum(n > book_metrics.LONG for n in intro.lengths) == 1
    assert sum(n > book_metrics.VERY_LONG for n in intro.lengths) == 0
    other = book_metrics.read_page("other", page("Other", paragraphs(LONG51)))
    assert sum(n > book_metrics.VERY_LONG for n in other.lengths) == 1


def make_book(root: Path, *, repeats: bool = True) -> Path:
    """Two chapters and an appendix (by its title), plus pages that are not chapters."""
    html = root / "html"
    (html / "_static").mkdir(parents=True)
    (html / "_sources").mkdir()
    shared = [REPEATED15, REPEATED14, SHORT10] if repeats else []
    (html / "intro.html").write_text(page("Introduction", paragraphs(
        LONG45, NUMBERS + " " + " ".join(shared), NO_SPLIT) + NOT_PROSE))
    (html / "methods.html").write_text(page("Methods", paragraphs(
        LONG51, "Methods differ here. " + " ".join(shared).upper().replace(" ", "\n  "),
        SHORT10) + NOT_PROSE))
    (html / "extra.html").write_text(page("Appendix: extra runs", paragraphs(
        "The appendix has words of its own that are counted apart.", REPEATED15 if repeats else "")))
    for junk in ("genindex.html", "search.html", "_static/x.html", "_sources/y.html"):
        (html / junk).write_text(page("Junk", paragraphs(REPEATED15, LONG51)))
    return html


def test_book_pages_appendix_and_repeats(tmp_path):
    pages = {p.name: p for p in book_metrics.read_book(make_book(tmp_path))}
    assert sorted(pages) == ["extra", "intro", "methods"]
    assert [p.appendix for p in (pages["extra"], pages["intro"], pages["methods"])] == [
        True, False, False]
    assert book_metrics.Page("appendix_b", "More").appendix
    repeats = book_metrics.repeated_sentences(list(pages.values()))
    assert repeats == {REPEATED15.lower(): ["extra", "intro", "methods"]}
    assert pages["intro"].numbers == 5 + 5  # NUMBERS, then 0.01, 64, 3, 2016 and 5.3 in NO_SPLIT


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "scripts/book_metrics.py", *args], cwd=REPO,
                          capture_output=True, text=True, timeout=60)


def test_cli_exit_codes(tmp_path):
    html = make_book(tmp_path / "a")
    pages = book_metrics.read_book(html)
    outside = sum(p.words for p in pages if not p.appendix)
    appendix = sum(p.words for p in pages if p.appendix)
    assert appendix > 0 and outside == sum(
        len(words(s)) for s in (LONG45, NUMBERS, REPEATED15, REPEATED14, SHORT10, NO_SPLIT,
                                LONG51, "Methods differ here.", REPEATED15, REPEATED14,
                                SHORT10, SHORT10, "Kept note words.", "Kept note words."))

    plain = run_cli(str(html))
    assert plain.returncode == 0, plain.stderr
    assert REPEATED15.lower() in plain.stdout and SHORT10.lower() not in plain.stdout
    assert f"prose words outside the appendix: {outside}" in plain.stdout
    assert "verdict: no limits set" in plain.stdout
    total = next(line for line in plain.stdout.splitlines() if line.startswith("total"))
    assert total.split()[1:] == [str(outside + appendix), "2", "1", "51", "10"]

    assert run_cli(str(html), "--fail-on-repeats").returncode == 1
    clean = make_book(tmp_path / "b", repeats=False)
    assert run_cli(str(clean), "--fail-on-repeats").returncode == 0
    held = run_cli(str(html), "--max-words-outside-appendix", str(outside))
    assert held.returncode == 0 and "verdict: PASS" in held.stdout
    broken = run_cli(str(html), "--max-words-outside-appendix", str(outside - 1))
    assert broken.returncode == 1 and "verdict: FAIL" in broken.stdout
    assert run_cli(str(tmp_path / "nothing")).returncode == 2


@pytest.mark.parametrize("name", ["genindex", "search"])
def test_index_pages_are_not_chapters(tmp_path, name):
    (tmp_path / f"{name}.html").write_text(page("Index", paragraphs("Words here.")))
    (tmp_path / "ch.html").write_text(page("Chapter", paragraphs("Words there.")))
    assert [p.name for p in book_metrics.read_book(tmp_path)] == ["ch"]
