"""Which result a chapter shows: the book's profile, and the smoke run in its place.

A chapter never trains: it asks `results(name)` for an experiment, which goes through
`ddpg.experiments.loading.run_or_load`. The profile comes from one setting, $DDPG_BOOK_PROFILE
(default ``full``). With ``full`` an experiment whose full-profile result is not stored
(or is damaged) falls back to the ``smoke`` profile (run here if need be, it takes about
a minute) and the caption says so: nothing in the book passes a smoke run for the
thesis's experiment.
"""
from __future__ import annotations

import os
from typing import NamedTuple

from ddpg.experiments.loading import run_or_load
from ddpg.experiments.registry import load_registry
from ddpg.experiments.store import ExperimentResult

# What the book shows, as experiments.yaml's ``book`` section declares it
# (`ddpg.experiments.registry.BookSuites`): the evaluation chapter's experiments, the
# remedies among them, and the profile shown by default and in a missing result's place.
_SUITES = load_registry().book
EVALUATION_EXPERIMENTS = _SUITES.evaluation
REMEDIES = _SUITES.remedies

PROFILE_ENV = "DDPG_BOOK_PROFILE"
DEFAULT_PROFILE = _SUITES.profile
FALLBACK_PROFILE = _SUITES.fallback


def book_profile() -> str:
    registry = load_registry()
    profile = os.environ.get(PROFILE_ENV, DEFAULT_PROFILE)
    if profile not in registry.profiles:
        raise ValueError(f"{PROFILE_ENV}: unknown profile {profile!r}; allowed: "
                         f"{', '.join(sorted(registry.profiles))}")
    return profile


def profile_notice():
    """A note for the top of a chapter built on the smoke profile (None otherwise): its
    runs check that the pipeline works end to end, and no number in it is a result."""
    profile = book_profile()
    if profile != FALLBACK_PROFILE:
        return None
    from IPython.display import Markdown

    e = load_registry().resolve("baseline", profile)
    return Markdown(
        f"**This page was built on the `{profile}` profile** ({len(e.run.seeds)} trials of "
        f"{e.run.total_steps:,} steps, shorter than every warm-up): it checks that the "
        "pipeline runs end to end, from the experiments file to the figures. Its numbers "
        "are not results; build with `DDPG_BOOK_PROFILE=full` (the default) for those.")


class Shown(NamedTuple):
    """An experiment's result as a chapter shows it, and which profile it came from."""
    result: ExperimentResult
    profile: str
    wanted: str

    @property
    def fell_back(self) -> bool:
        return self.profile != self.wanted

    @property
    def provisional(self) -> bool:
        """Whether a verdict drawn from this result is provisional: not every trial of the
        profile is stored yet, or another profile's result stands in."""
        return self.fell_back or not self.result.complete

    @property
    def note(self) -> str:
        """A sentence for the caption: where these numbers come from."""
        head, detail = self.note_parts
        return head + detail

    @property
    def note_parts(self) -> tuple[str, str]:
        """The caption's note in two parts: its head (the profile and how many trials of
        how many steps), which should stand out, and the rest of the sentence, with what
        explains it (a partial result, or the profile standing in for the one wanted and
        why), which is running text."""
        result = self.result
        e = result.experiment
        stored, declared, steps = len(result.trials), result.trials_declared, e.run.total_steps
        if stored == declared:
            head, detail = f"Profile '{self.profile}': {stored} trials of {steps:,} steps", ""
        else:
            head = f"Profile '{self.profile}': {stored} of {declared} trials of {steps:,} steps"
            detail = f" (partial: the verdict is provisional; {e.command} adds the rest)"
        if self.fell_back:
            detail += f" ({result.fallback_reason})"
        return head, detail + "."


def results(name: str, profile: str | None = None) -> Shown:
    """The result a chapter shows: the book's profile, or the smoke run in its place when
    the full result is not stored (or is damaged), which the caption then says."""
    wanted = profile or book_profile()
    fallback = FALLBACK_PROFILE if wanted == DEFAULT_PROFILE else None
    result = run_or_load(name, wanted, show_progress=False, fallback=fallback)
    return Shown(result, result.experiment.profile, wanted)
