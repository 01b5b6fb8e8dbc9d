"""The book-build benchmark's helpers and its section of RESULTS.md (the build itself is
what the benchmark times; it is not run here)."""
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))
import book_build  # noqa: E402
import write_results  # noqa: E402


def test_the_results_folder_holds_the_committed_profiles_only(tmp_path):
    linked = book_build.committed_results(tmp_path / "results")
    names = {p.name for p in linked.iterdir()}
    assert "smoke" not in names  # never committed: a fresh clone runs it during the build
    assert "full" in names
    for p in linked.iterdir():
        assert p.is_symlink() and p.resolve() == (ROOT / "results" / p.name).resolve()


def _record(load):
    return {"profile": "full", "seconds": 180.0,
            "page_execution_seconds": {"intro": 1.0, "evaluation": 74.3, "summary": 42.0},
            "results_held": {"full": {"experiments": 15, "complete": 12, "trials_stored": 120,
                                      "trials_declared": 150, "missing": ["dqn"]}},
            "load_average_before": load, "load_average_after": load,
            "device": {"platform": "cpu", "cpu": "AMD EPYC", "cpu_count": "2"},
            "git_commit": "abc", "finished": "2026-12-20T12:00:00+00:00",
            "command": "python benchmarks/book_build.py --record"}


def test_the_section_orders_pages_by_time_and_says_whether_the_machine_was_busy():
    text = write_results.book_build_section(_record(2.3))
    assert "It took 3.0 min in all" in text
    rows = [line for line in text.splitlines() if line.startswith("| ") and "execution" not in line]
    assert rows == ["| evaluation | 74 |", "| summary | 42 |", "| intro | 1 |"]
    assert "Other work shared the machine (load average up to 2.3 on 2 cores)" in text
    assert "- full: 12 of 15 experiments complete, 120 of 150 trials; nothing stored for dqn" in text
    assert "otherwise idle (load average at most 0.1)" in write_results.book_build_section(_record(0.1))
