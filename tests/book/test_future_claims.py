"""The future work's claims: each verdict flips when its result does, on hand-built results;
and each claim, text and rule, stood in the code that produced its experiments' first full
result (a claim written after its result would be a claim fitted to it)."""
import ast
import dataclasses
import json
import subprocess

import numpy as np
import pytest
from test_book import _shown

from ddpg.book.claims import decide
from ddpg.book.measures import ACTION
from ddpg.book.future_work.claims import FUTURE_CLAIMS, early_returns, future_claim_experiments
from ddpg.experiments.registry import REPO_ROOT, load_registry

CLAIMS_FILE = "ddpg/book/future_work/claims.py"


def _claim(experiment):
    return next(c for c in FUTURE_CLAIMS if c.experiments[0] == experiment)


def _declared(name):
    return name in load_registry().experiments


def test_every_claims_experiment_is_declared():
    missing = [n for n in future_claim_experiments() if not _declared(n)]
    assert not missing, missing


@pytest.mark.parametrize("name", ["weight_norm", "layer_norm"])
def test_a_normalization_verdict_flips_with_its_balancing_share(name):
    shown = {n: _shown(n, "full", 0, 400.0) for n in ("batch_norm_canonical", "batch_norm_ddpg_paper")}
    shown["baseline"] = _shown("baseline", "full", 9, 400.0)
    shown[name] = _shown(name, "full", 8, 400.0)
    assert decide(_claim(name), shown)[0] == "reproduced"
    shown[name] = _shown(name, "full", 0, 400.0)  # balances no more often than batch norm
    verdict, measured = decide(_claim(name), shown)
    assert verdict == "not reproduced" and "0 of 10 trials balance, against batch norm's 0 of 10 in each placement" in measured
    shown[name] = _shown(name, "full", 8, 100.0)  # balances, but far below the reference
    assert decide(_claim(name), shown)[0] == "not reproduced"
    # A partial run is counted, not given as a share: 2 of its 2 stored trials, not "100%".
    shown[name] = _shown(name, "full", 2, 400.0, trials=2)
    assert "; 2 of 2 trials balance, against batch norm's 0 of 10 in each placement" \
        in decide(_claim(name), shown)[1]
    shown["batch_norm_ddpg_paper"] = _shown("batch_norm_ddpg_paper", "full", 1, 400.0)
    assert decide(_claim(name), shown)[1].endswith(
        "against batch norm's 0 of 10 (canonical) and 1 of 10 (the DDPG paper's)")


def test_the_prioritized_verdict_reads_the_early_curve():
    shown = {"baseline": _shown("baseline", "full", 9, 400.0),
             "prioritized_replay": _shown("prioritized_replay", "full", 9, 500.0)}
    # Three hand-built evaluations, all in the first half of the budget.
    np.testing.assert_allclose(early_returns(shown["prioritized_replay"]), (-500 + 500 + 500) / 3)
    assert decide(_claim("prioritized_replay"), shown)[0] == "reproduced"
    shown["prioritized_replay"] = _shown("prioritized_replay", "full", 9, 300.0)
    assert decide(_claim("prioritized_replay"), shown)[0] == "not reproduced"


def test_the_freed_reference_must_both_switch_less_and_score_higher():
    shown = {"baseline": _shown("baseline", "full", 9, 400.0)}
    # Hand-built episodes hold a constant action: no change per step in either, so the
    # first half of the rule fails whatever the returns.
    shown["baseline_freed"] = _shown("baseline_freed", "full", 9, 500.0)
    verdict, measured = decide(_claim("baseline_freed"), shown)
    assert verdict == "not reproduced" and "0.00 vs the reference's 0.00" in measured
    switching = shown["baseline"].result.test_trajectories.copy()
    switching[:, -1, 1::2, ACTION] = 1.0  # the reference's last test flips its action every step
    reference = shown["baseline"].result
    shown["baseline"] = shown["baseline"]._replace(result=dataclasses.replace(
        reference, metrics=dict(reference.metrics, test_trajectories=switching)))
    assert decide(_claim("baseline_freed"), shown)[0] == "reproduced"
    # Switching less is not enough: a lower median return fails the second half.
    shown["baseline_freed"] = _shown("baseline_freed", "full", 9, 300.0)
    verdict, measured = decide(_claim("baseline_freed"), shown)
    assert verdict == "not reproduced" and "final return median 300 vs 400" in measured


def claims_in(source: str) -> set[tuple[str, str]]:
    """(text, rule) of every `Claim(...)` in a claims file's source whose two are literals."""
    found = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Call) and getattr(node.func, "id", None) == "Claim":
            text, _, rule = node.args[:3]
            if isinstance(text, ast.Constant) and isinstance(rule, ast.Constant):
                found.add((text.value, rule.value))
    return found


def claims_at(commit: str) -> set[tuple[str, str]]:
    """`claims_in` the claims file as it stood at `commit` (none before it existed)."""
    shown = subprocess.run(["git", "show", f"{commit}:{CLAIMS_FILE}"], cwd=REPO_ROOT,
                           capture_output=True, text=True)
    return claims_in(shown.stdout) if shown.returncode == 0 else set()


def first_full_commit(name: str) -> str | None:
    """The code commit of an experiment's earliest stored full-profile group, or None."""
    path = REPO_ROOT / "results" / "full" / name / "manifest.json"
    if not path.exists():
        return None
    groups = json.loads(path.read_text())["groups"]
    return min(groups, key=lambda g: g["started"])["git_commit"]


def _history():
    inside = subprocess.run(["git", "rev-parse", "--is-inside-work-tree"], cwd=REPO_ROOT,
                            capture_output=True, text=True)
    if inside.returncode != 0:
        pytest.skip("not a git checkout: the claims' history cannot be read")


def test_each_claim_stood_in_the_code_of_its_experiments_first_full_result():
    _history()
    late = []
    for claim in FUTURE_CLAIMS:
        # The claim's own variant (its first experiment); the others are references that
        # existed long before.
        commit = first_full_commit(claim.experiments[0])
        if commit is not None and (claim.text, claim.rule) not in claims_at(commit):
            late.append(f"{claim.experiments[0]}: first result by {commit[:8]}, whose "
                        f"{CLAIMS_FILE} lacks the claim {claim.text!r} with its rule")
    assert not late, "\n".join(late)


def test_the_check_reads_every_claim_and_names_code_from_before_them():
    # Every claim's text and rule are literals the check can read (an f-string would hide it).
    assert claims_in((REPO_ROOT / CLAIMS_FILE).read_text()) == {(c.text, c.rule) for c in FUTURE_CLAIMS}
    _history()
    before = "6fc34a7"  # the last commit before the future work's claims existed
    if subprocess.run(["git", "cat-file", "-e", before], cwd=REPO_ROOT).returncode != 0:
        pytest.skip("a shallow clone: the commit before the claims is not in it")
    assert claims_at(before) == set()
