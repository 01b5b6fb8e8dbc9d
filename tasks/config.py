"""The task configuration: which reward, which start, which observation, how long."""
from __future__ import annotations

import dataclasses
from typing import Mapping

from tasks.rewards import make_reward

STARTS = ("swingup", "balance")
OBSERVATIONS = ("state", "dm_control")


@dataclasses.dataclass(frozen=True)
class TaskConfig:
    """The cart-pole task of the thesis, with its options.

    Attributes:
      reward: name of the reward (see `tasks.rewards.REWARDS`).
      reward_params: parameters of that reward, e.g. ``{"magnitude": 4.0}``; any reward
        takes ``shift``, a constant added to every step's reward.
      start: ``swingup`` (pole hanging down, dm_control's swing-up start) or ``balance``
        (pole near upright, dm_control's balance start: the easy task).
      observation: ``state`` (the thesis's 4-d state: s0, s1 wrapped to [-pi, pi) with 0
        upright, s2, s3) or ``dm_control`` (its 5-d cart position, cos, sin, velocities).
      episode_length: steps per episode, every episode (10 ms each; 1000 = 10 s).
    """

    reward: str = "handcrafted"
    reward_params: Mapping[str, float] = dataclasses.field(default_factory=dict)
    start: str = "swingup"
    observation: str = "state"
    episode_length: int = 1000

    def __post_init__(self):
        make_reward(self.reward, self.reward_params)  # validates name and parameters
        if self.start not in STARTS:
            raise ValueError(f"start: unknown {self.start!r}; allowed: {', '.join(STARTS)}")
        if self.observation not in OBSERVATIONS:
            raise ValueError(f"observation: unknown {self.observation!r}; "
                             f"allowed: {', '.join(OBSERVATIONS)}")
        if (isinstance(self.episode_length, bool) or not isinstance(self.episode_length, int)
                or self.episode_length < 1):
            raise ValueError(f"episode_length: must be an integer >= 1, got {self.episode_length!r}")

    @property
    def observation_size(self) -> int:
        return 4 if self.observation == "state" else 5

    def reward_fn(self):
        return make_reward(self.reward, self.reward_params)

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["reward_params"] = dict(self.reward_params)
        return d
