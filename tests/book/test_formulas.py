"""The rewards the book writes out as formulas are the ones the code computes: each
formula's constants are read from the reward's own defaults, so a changed default fails
here until the prose says the same."""
from pathlib import Path

from tasks.rewards import reward_parameters

BOOK = Path(__file__).resolve().parents[2] / "book"


def test_the_handcrafted_reward_in_the_implementation_chapter_has_the_codes_constants():
    p = reward_parameters("handcrafted")
    formula = (f"r = {p['cos_weight']} \\cos s_1 - {p['action_cost']}\\, a^2 - "
               f"{p['position_cost']}\\, |s_0| - {p['spin_cost']}\\, s_3^2")
    assert formula in (BOOK / "implementation.md").read_text()


def test_the_sparse_reward_in_the_evaluation_has_the_codes_constants():
    p = reward_parameters("sparse")
    text = (BOOK / "evaluation.md").read_text()
    assert f"$r = k\\,(|s_1| < {p['threshold']}) - {p['action_cost']}\\,a^2$" in text
    assert f"enters $|s_1| < {p['threshold']}$" in text
