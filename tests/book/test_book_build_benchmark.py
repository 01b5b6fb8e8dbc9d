"""The book-build benchmark's helpers and its section of RESULTS.md (the build itself is
what the benchmark times; it is not run here)."""
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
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


def _record(load, other=None):
    return {"profile": "full", "seconds": 180.0,
            "page_execution_seconds": {"intro": 1.0, "evaluation": 74.3, "summary": 42.0},
            "results_held": {"full": {"experiments": 15, "complete": 12, "trials_stored": 120,
                                      "trials_declared": 150, "missing": ["dqn"]}},
            "load_average_before": load, "load_average_after": load,
            **({} if other is None else {"other_cores_busy": other}),
            "device": {"platform": "cpu", "cpu": "AMD EPYC", "cpu_count": "2"},
            "git_commit": "abc", "finished": "2026-12-20T12:00:00+00:00",
            "command": "python benchmarks/book_build.py --record"}


def test_the_section_orders_pages_by_time_and_says_whether_other_work_shared_the_machine():
    text = write_results.book_build_section(_record(2.3, other=0.8))
    assert "It took 3.0 min in all" in text
    rows = [line for line in text.splitlines() if line.startswith("| ") and "execution" not in line]
    assert rows == ["| evaluation | 74 |", "| summary | 42 |", "| intro | 1 |"]
    assert "Other work shared the machine: it kept 0.80 of its 2 cores busy on average" in text
    assert "- full: 12 of 15 experiments complete, 120 of 150 trials; nothing stored for dqn" in text
    alone = write_results.book_build_section(_record(1.6, other=0.03))
    assert "Nothing else worked beside it: other processes kept 0.03 of its 2 cores" in alone
    assert "shared" not in alone


def test_a_record_without_the_measure_gives_the_load_averages_and_no_verdict():
    # the load average counts the build's own processes and lags the work before it
    text = write_results.book_build_section(_record(1.6))
    assert "load average was 1.6 as it began and 1.6 as it ended, on 2 cores" in text
    assert "was not recorded" in text
    assert "Other work shared" not in text and "Nothing else" not in text


def test_other_work_is_the_machines_busy_time_less_the_builds_own():
    assert book_build.other_cores_busy((100.0, 150.0), (10.0, 30.0), 10.0) == 3.0
    assert book_build.other_cores_busy((100.0, 110.0), (10.0, 30.0), 10.0) == 0.0  # ticks' rounding
    assert book_build.other_cores_busy((None, None), (10.0, 30.0), 10.0) is None


def test_a_childs_cpu_time_counts_as_the_builds_own_and_as_the_machines():
    """The measure's two clocks, on a real child process that spins for 0.4 s of CPU: the
    build's own time (its finished children's) grows by that, and the machine's busy time
    (/proc/stat, every process) by at least that, so the child is not counted as other work."""
    machine, own = book_build.machine_busy_seconds(), book_build.own_busy_seconds()
    if machine is None:
        pytest.skip("no /proc/stat here")
    subprocess.run([sys.executable, "-c", "import time\nt = time.process_time()\n"
                    "while time.process_time() - t < 0.4: pass"], check=True)
    spent = book_build.own_busy_seconds() - own
    assert spent >= 0.4
    assert book_build.machine_busy_seconds() - machine >= 0.9 * spent
