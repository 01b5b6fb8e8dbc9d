"""What a training run returns, whatever its backend."""
from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import numpy as np

TRAJECTORY_FIELDS = ("action", "cart_position", "pole_angle_over_pi")


@dataclasses.dataclass
class TrainResult:
    """Arrays of a run; S seeds, E evaluations, T steps of an episode.

    Attributes:
      eval_steps: (E,) training steps at which the policy was tested (0 = initial policy).
      test_returns: (S, E, eval_episodes) returns of the deterministic policy.
      test_trajectories: (S, E, T, 3) the first test episode of each evaluation:
        action a_t, cart position s0 and pole angle s1 / pi (the thesis's Figure 5.1).
      train_returns: (S, total_steps / episode_length) returns of the exploring episodes.
      train_metrics: name -> (S, E - 1) means over each chunk's updates (NaN before any).
      final_state: the agents' final states (a pytree with a leading seed axis).
    """

    eval_steps: np.ndarray
    test_returns: np.ndarray
    test_trajectories: np.ndarray
    train_returns: np.ndarray
    train_metrics: dict[str, np.ndarray]
    final_state: Any = None

    def arrays(self) -> dict[str, np.ndarray]:
        out = {"eval_steps": self.eval_steps, "test_returns": self.test_returns,
               "test_trajectories": self.test_trajectories, "train_returns": self.train_returns}
        out.update({f"metric_{k}": v for k, v in self.train_metrics.items()})
        return out


class History(NamedTuple):
    """What a run has gathered so far, seeds first in every entry: one entry per
    evaluation (test returns (S, episodes), trajectories (S, T, 3)) or per chunk of
    `eval_every` steps (the exploring episodes' returns (S, n), metrics name -> (S,)).
    Both training loops build one, and the checkpointer saves and restores it."""

    test_returns: list
    test_trajectories: list
    train_returns: list
    metrics: list

    @staticmethod
    def of_seeds(histories: list["History"]) -> "History":
        """One history from per-seed ones (each entry without the seed axis)."""
        def stack(entries, dtype=None):
            return [np.asarray(np.stack(e), dtype) for e in zip(*entries)]

        return History(stack([h.test_returns for h in histories]),
                       stack([h.test_trajectories for h in histories]),
                       stack([h.train_returns for h in histories], np.float32),
                       [{k: np.asarray([m[k] for m in ms], np.float32) for k in ms[0]}
                        for ms in zip(*[h.metrics for h in histories])])

    def to_result(self, eval_every: int, final_state=None) -> TrainResult:
        return TrainResult(
            eval_steps=np.arange(len(self.test_returns)) * eval_every,
            test_returns=np.stack(self.test_returns, 1),
            test_trajectories=np.stack(self.test_trajectories, 1),
            train_returns=np.concatenate(self.train_returns, axis=1),
            train_metrics={k: np.stack([m[k] for m in self.metrics], 1) for k in self.metrics[0]},
            final_state=final_state)
