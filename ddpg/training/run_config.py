"""How long to train, on which backend, with which seeds, and how to evaluate."""
from __future__ import annotations

import dataclasses

BACKENDS = ("mjx", "dm_control")
CHOICES = {"backend": BACKENDS}


@dataclasses.dataclass(frozen=True)
class RunConfig:
    """A training run, apart from the agent and the task.

    Attributes:
      total_steps: environment steps per seed (one update per step after the warm-up).
      seeds: one trial per seed; on the mjx backend they run together (`ddpg.training.seed_layout`).
      eval_every: steps between evaluations of the deterministic policy (also the chunk
        of steps compiled as one scan); a multiple of the episode length.
      eval_episodes: test episodes per evaluation, from the same start states each time.
      backend: ``mjx`` (the whole run compiled, seeds side by side) or ``dm_control`` (a host
        loop on the reference environment, one seed after another).
    """

    total_steps: int
    seeds: tuple[int, ...] = (0,)
    eval_every: int = 10_000
    eval_episodes: int = 2
    backend: str = "mjx"

    def validate(self, episode_length: int) -> "RunConfig":
        def is_int(v):
            return isinstance(v, int) and not isinstance(v, bool)

        for name in ("total_steps", "eval_every", "eval_episodes"):
            value = getattr(self, name)
            if not is_int(value) or value < 1:
                raise ValueError(f"{name}: must be an integer >= 1, got {value!r}")
        if not self.seeds or not all(is_int(s) and s >= 0 for s in self.seeds):
            raise ValueError(f"seeds: must be one or more integers >= 0, got {self.seeds!r}")
        if len(set(self.seeds)) != len(self.seeds):
            raise ValueError(f"seeds: must be distinct, got {self.seeds!r}")
        if self.backend not in BACKENDS:
            raise ValueError(f"backend: unknown {self.backend!r}; allowed: {', '.join(BACKENDS)}")
        if self.eval_every % episode_length:
            raise ValueError(f"eval_every: must be a multiple of episode_length "
                             f"({episode_length}), got {self.eval_every}")
        if self.total_steps % self.eval_every:
            raise ValueError(f"total_steps: must be a multiple of eval_every "
                             f"({self.eval_every}), got {self.total_steps}")
        return self

    @property
    def num_evaluations(self) -> int:
        """Evaluations at steps 0, eval_every, ..., total_steps."""
        return self.total_steps // self.eval_every + 1

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["seeds"] = list(self.seeds)
        return d


def fresh_start_seed(trial: int) -> int:
    """The seed of trial `trial`'s starts when its final policy is run again after training:
    10_000 + trial, apart from every training and test seed."""
    return 10_000 + trial
