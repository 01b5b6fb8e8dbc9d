"""What a training run returns, whatever its backend."""
from __future__ import annotations

import dataclasses
from typing import Any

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
