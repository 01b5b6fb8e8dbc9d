"""What a stored critic_ranking analysis (`ddpg.critic_ranking`) shows, per trial: whether
its actor is pinned on the fresh episode, how many units of each hidden layer of its critic
are still alive there, how often the critic is flat in the action (one Q whatever the
action), how much it prefers the actor's action to rest, and how often it ranks the
actor's rail highest; with the book's table and sentence.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from ddpg import measures


@dataclasses.dataclass(frozen=True)
class Ranking:
    """One trial's critic over the states of its actor's episode."""

    trial: int
    pinned: bool            # the episode at full force one way (`measures.pinned`'s rule)
    alive: tuple[int, ...]  # per hidden layer, units alive at some state and grid action
    flat: float             # share of steps whose Q is the same at every grid action
    preference: float       # median over steps of Q(s, pi(s)) - Q(s, 0)
    rail_best: float        # share of steps whose best grid action is the actor's own rail


def rankings(stored: dict) -> list[Ranking]:
    """Per trial, from a stored critic_ranking result: its actor pinned or not, its
    critic's live units, how often the critic is flat in the action, how much it prefers
    the actor's action to rest, and how often it ranks the actor's rail highest (a flat
    critic ranks no action above another, so its steps count as not)."""
    grid = stored["grid"]
    rest = int(np.argmin(np.abs(grid)))
    out = []
    for i, trial in enumerate(stored["trials"]):
        action, q_actor, q_grid = stored["action"][i], stored["q_actor"][i], stored["q_grid"][i]
        side = 1.0 if np.mean(action >= 0) >= 0.5 else -1.0  # the commoner direction
        rail = int(np.argmin(np.abs(grid - side)))
        flat = np.ptp(q_grid, axis=1) == 0.0
        best = np.where(flat, -1, np.argmax(q_grid, axis=1))
        out.append(Ranking(
            trial=int(trial),
            pinned=bool(measures.one_way_share(action) >= measures.PINNED),
            alive=tuple(int(a) for a in stored["alive"][i]),
            flat=float(flat.mean()),
            preference=float(np.median(q_actor - q_grid[:, rest])),
            rail_best=float(np.mean(best == rail))))
    return out


def table_rows(found: list[Ranking], sizes) -> list[dict[str, str]]:
    """One row per trial, for the book's table."""
    return [{"trial": str(r.trial), "pinned": "yes" if r.pinned else "no",
             "live units per hidden layer": " / ".join(
                 f"{a} of {n}" for a, n in zip(r.alive, sizes)),
             "steps with Q flat in a": f"{r.flat:.0%}",
             "median Q(s, pi(s)) - Q(s, 0)": f"{r.preference:+.4f}",
             "steps with the actor's rail best": f"{r.rail_best:.0%}"} for r in found]


def dead_sentence(found: list[Ranking], sizes, action_layer: int, cost: float) -> str:
    """How many critics have no live unit left in a hidden layer at or after the one the
    action enters (so Q cannot depend on the action there), of the pinned trials and of
    the others, and what that means for the actor's gradient; as a sentence."""
    if not found:
        raise ValueError("found: no trial to describe")

    def dead(r: Ranking) -> bool:
        return any(a == 0 for a in r.alive[action_layer:])

    parts = []
    for pinned, words in ((True, "pinned"), (False, "not pinned")):
        group = [r for r in found if r.pinned == pinned]
        if group:
            parts.append(f"{sum(dead(r) for r in group)} of the {len(group)} {words} on it")
    text = (f"On the states of their actor's fresh episode, the critics with no live unit "
            f"left in a hidden layer where the action has entered (of {', '.join(str(n) for n in sizes[action_layer:])} "
            f"units): " + ", and ".join(parts) + ".")
    if any(dead(r) for r in found):
        text += (" Such a critic returns one number whatever the action, so its gradient "
                 "with respect to the action, all that the actor's update follows, is "
                 "exactly zero on those states, the ones its actor now visits and stores: "
                 "the transitions it collects cannot move it, and the action cost, the "
                 f"{cost:g} that separates full force from rest, cannot reach it through "
                 "them.")
    return text
