"""The task configuration: which reward, which start, which observation, how long."""
from __future__ import annotations

import dataclasses
from typing import Mapping

from tasks import cartpole
from tasks.rewards import REWARDS, make_reward

STARTS = ("swingup", "balance")
OBSERVATIONS = ("state", "dm_control")
# The allowed values of the fields that take a name (what a command line's help lists).
CHOICES = {"reward": tuple(REWARDS), "start": STARTS, "observation": OBSERVATIONS}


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
      episode_length: control steps per episode, every episode (1000 of 0.01 s = 10 s).
      control_timestep: seconds per control step (dm_control's ``control_timestep``): the
        action is held for ``control_timestep / 0.01`` physics steps of the model, and the
        reward is given once per control step. 0.01 s is dm_control's cart-pole; the thesis's
        author ran his own tasks at 0.05 s.
    """

    reward: str = "handcrafted"
    reward_params: Mapping[str, float] = dataclasses.field(default_factory=dict)
    start: str = "swingup"
    observation: str = "state"
    episode_length: int = 1000
    control_timestep: float = cartpole.PHYSICS_TIMESTEP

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
        cartpole.physics_steps_per_control(self.control_timestep)  # validates it

    @property
    def physics_steps(self) -> int:
        """Physics steps of the model per control step."""
        return cartpole.physics_steps_per_control(self.control_timestep)

    @property
    def observation_size(self) -> int:
        return 4 if self.observation == "state" else 5

    def reward_fn(self):
        return make_reward(self.reward, self.reward_params)

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["reward_params"] = dict(self.reward_params)
        return d
