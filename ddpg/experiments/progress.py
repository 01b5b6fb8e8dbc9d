"""How far a profile's experiments have come: trials stored, environment steps still to
train, and the speed the stored trial groups actually ran at.

What a reader (or whoever plans the next runs) needs to know about a suite that is
produced in groups of trials over many sittings: for each experiment, how many of its
declared trials are stored under the current config and code version (a stale or damaged
result counts as none), and how many seed-steps remain. The rate is measured, not
assumed: the seed-steps of the stored groups over their wall time, read from their
manifests, per kind of device.
"""
from __future__ import annotations

import dataclasses
import math

from ddpg.experiments import manifest, store, throughput
from ddpg.experiments.registry import Registry, load_registry


def learning_steps(steps: int, warmup_steps: int) -> int:
    """The steps of a trial of `steps` that update the networks: those after the warm-up."""
    return steps - min(warmup_steps, steps)


@dataclasses.dataclass(frozen=True)
class Progress:
    """One experiment of a profile: what is stored and what remains."""

    name: str
    figure: str
    state: str            # done, partial, stale, damaged or not run (`store.inspect`)
    trials_stored: int
    trials_declared: int
    steps: int            # environment steps per trial
    groups: tuple[dict, ...] = ()  # the stored groups' records (manifest "groups")
    bytes_stored: int = 0  # what the stored result's files take (manifest "files")
    shape: tuple = ()     # what one of its steps costs to compute (`cost_shape`)
    warmup_steps: int = 0  # steps per trial before the first update (at most `steps`)
    keeps_networks: bool = True  # whether its result stores the final networks
    network_bytes: int = 0  # what of `bytes_stored` the final networks take

    @property
    def remaining_seed_steps(self) -> int:
        return (self.trials_declared - self.trials_stored) * self.steps

    @property
    def learning_steps(self) -> int:
        return learning_steps(self.steps, self.warmup_steps)

    @property
    def remaining_learning_seed_steps(self) -> int:
        return (self.trials_declared - self.trials_stored) * self.learning_steps

    @property
    def complete(self) -> bool:
        return self.trials_stored >= self.trials_declared


def book_suites(registry: Registry | None = None) -> dict[str, tuple[str, ...]]:
    """What the book reads, by profile (experiments.yaml's ``book``): the evaluation
    chapter's experiments and those pending for it in the book's profile, and the fidelity
    chapter's pilots and bridge points in the pilot profile."""
    registry = registry or load_registry()
    book = registry.book
    bridge = tuple(p.experiment for points in registry.bridges.values() for p in points)
    return {book.profile: book.evaluation + book.pending,
            "pilot": book.pilots + book.deviation_pilots + bridge}


def suite_progress(names, profile: str, registry: Registry | None = None) -> list[Progress]:
    """`Progress` of each named experiment in `profile`, in the order given."""
    registry = registry or load_registry()
    rows = []
    for name in names:
        experiment = registry.resolve(name, profile)
        rows.append(of_inspection(name, experiment, store.inspect(experiment)))
    return rows


# The agent fields that set what one environment step costs to compute: the update's
# minibatch, the networks' widths, batch normalization, and whether a memory is sampled.
# The rest (learning rates, noise, rewards, warm-ups) change what is learned, not the work
# per step. Stored groups of batch 256 ran about four times slower per seed-step on this
# project's CPUs than those of batch 32: a rate pooled over both estimates neither.
COST_FIELDS = ("batch_size", "use_replay", "actor_hidden", "critic_hidden", "batch_norm",
               "hidden", "num_actions")


def cost_shape(experiment) -> tuple:
    """What sets the compute of one of the experiment's steps: its algorithm, the physics
    steps per action, and its agent's `COST_FIELDS` (those it has), as (field, value)
    pairs. Experiments of one shape train at about one speed on one machine."""
    agent = experiment.agent
    return (("algorithm", experiment.algorithm),
            ("control_timestep", experiment.task.control_timestep),
            *((field, getattr(agent, field)) for field in COST_FIELDS if hasattr(agent, field)))


def of_inspection(name: str, experiment, found: store.Inspection) -> Progress:
    """The `Progress` that one `store.inspect` of the experiment gives (the status table
    builds its rows from the same inspection, so the store is read once for both)."""
    stored = found.result
    shape = cost_shape(experiment)
    warmup = int(getattr(experiment.agent, "warmup_steps", 0))
    if stored is None:
        return Progress(name, experiment.figure, found.state, 0, len(experiment.run.seeds),
                        experiment.run.total_steps, shape=shape, warmup_steps=warmup,
                        keeps_networks=experiment.keep_networks)
    files = stored.manifest.get("files") or {}
    return Progress(name, experiment.figure, found.state, len(stored.trials),
                    len(experiment.run.seeds), experiment.run.total_steps,
                    tuple(stored.groups), sum(int(f.get("bytes") or 0) for f in files.values()),
                    shape, warmup, experiment.keep_networks,
                    int((files.get(store.PARAMS) or {}).get("bytes") or 0))


@dataclasses.dataclass(frozen=True)
class Rate:
    """Seed-steps per second of wall time that stored groups ran at on one kind of device
    (and, where `model` is set, on one model of it), and the same wall time over their
    learning seed-steps only (those after the warm-up), which is what estimates divide by.

    A warm-up step only acts and stores, at less than a tenth of the cost of a step that
    also updates. So an experiment with a 100k warm-up of 1M steps, priced at the
    seed-step rate of groups with a 10k warm-up, would come out about a tenth too long;
    counting its warm-up as free is closer (its 100k steps take seconds of a half-hour
    group). `learning_steps_per_s` is None where the groups had no learning step.
    """

    seed_steps_per_s: float
    groups: int
    device_kind: str
    model: str | None = None
    learning_steps_per_s: float | None = None
    # The same two rates of the slowest single group pooled (None: as the pool). Hosts of
    # one model name have run the same group three times as fast as each other, so the
    # pool can promise a time that a slow host of the name does not keep.
    slowest_seed_steps_per_s: float | None = None
    slowest_learning_steps_per_s: float | None = None

    def at_slowest(self) -> "Rate":
        """This rate as its slowest pooled group ran: what a plan that must not overrun
        prices a group at."""
        return dataclasses.replace(
            self, seed_steps_per_s=self.slowest_seed_steps_per_s or self.seed_steps_per_s,
            learning_steps_per_s=self.slowest_learning_steps_per_s or self.learning_steps_per_s,
            slowest_seed_steps_per_s=None, slowest_learning_steps_per_s=None)

    def hours_for(self, seed_steps: int) -> float:
        return seed_steps / self.seed_steps_per_s / 3600

    def prices_learning(self, learning_seed_steps: int) -> bool:
        """Whether `seconds_for` prices these learning steps at the learning rate (there is
        one, and something to learn), rather than every step at the seed-step rate."""
        return bool(self.learning_steps_per_s and learning_seed_steps)

    def seconds_for(self, seed_steps: int, learning_seed_steps: int) -> float:
        """The wall time of `seed_steps`, of which `learning_seed_steps` update: the
        learning ones at `learning_steps_per_s`, the warm-up counted free; all of them at
        `seed_steps_per_s` where `prices_learning` says no."""
        if self.prices_learning(learning_seed_steps):
            return learning_seed_steps / self.learning_steps_per_s
        return seed_steps / self.seed_steps_per_s


def _kind(group: dict) -> str | None:
    """The kind of device a stored group ran on: cpu, gpu, tpu."""
    return manifest.processor_platform(group.get("device"))


def _model(group: dict) -> str:
    """The model a stored group ran on (`manifest.processor_model`: the CPU's name on a CPU,
    the accelerator's kind else), "unknown" where its record names none."""
    return manifest.processor_model(group.get("device")) or "unknown"


def _busy_share(group: dict, trials: int) -> float:
    """The share of its machine's devices a group kept busy: min(trials, devices) of them
    (1 where the manifest does not say how many devices there were)."""
    devices = manifest.device_count(group.get("device"))
    if devices < 1 or trials < 1:
        return 1.0
    return min(trials, devices) / devices


def measured_rate(rows: list[Progress], device_kind: str = "cpu",
                  model: str | None = None) -> Rate | None:
    """The rate of every stored group of `rows` that ran on `device_kind` (and on `model`,
    where given): their seed-steps (a resumed group counts only the steps it trained after
    its resume) over their wall time, both summed. Training, evaluation and checkpoints are
    all in it, and whatever shared the machine with the run: it is the speed results were
    actually made at. A group of fewer trials than its machine had devices left the rest
    idle, so only its busy devices' share of its wall time counts: the rate is always that
    of a full machine, which is what `plan.group_seconds` divides among the devices (else
    a stored 1-trial group would halve the rate on 2 cores and double every estimate).
    The learning rate is the same wall time over the learning seed-steps (those after the
    row's warm-up, and after a resume). None when no such group is stored. The slowest
    single group's two rates come with it (`Rate.at_slowest`)."""
    seed_steps, learning, wall, groups = 0, 0, 0.0, 0
    slowest, slowest_learning = math.inf, math.inf
    for row in rows:
        for group in row.groups:
            if _kind(group) != device_kind or not group.get("wall_time_s"):
                continue
            if model is not None and _model(group) != model:
                continue
            resumed = int(group.get("resumed_from_step") or 0)
            trials = len(group.get("trials") or ())
            own_steps = (row.steps - resumed) * trials
            own_learning = learning_steps(row.steps, max(resumed, row.warmup_steps)) * trials
            own_wall = float(group["wall_time_s"]) * _busy_share(group, trials)
            seed_steps, learning, wall = seed_steps + own_steps, learning + own_learning, wall + own_wall
            groups += 1
            if own_wall > 0 and own_steps > 0:
                slowest = min(slowest, own_steps / own_wall)
                if own_learning > 0:
                    slowest_learning = min(slowest_learning, own_learning / own_wall)
    if not groups or wall <= 0 or seed_steps <= 0:
        return None
    return Rate(seed_steps / wall, groups, device_kind, model,
                learning / wall if learning > 0 else None,
                slowest if math.isfinite(slowest) else None,
                slowest_learning if math.isfinite(slowest_learning) else None)


def measured_rates(rows: list[Progress], device_kind: str = "cpu") -> list[Rate]:
    """`measured_rate` per model of `device_kind`, fastest first. Hosts of one kind can
    differ by a factor of two or more, so one rate averaged over all of them says how fast
    no machine ran."""
    models = {_model(g) for row in rows for g in row.groups if _kind(g) == device_kind}
    rates = [measured_rate(rows, device_kind, m) for m in sorted(models)]
    return sorted((r for r in rates if r is not None), key=lambda r: -r.seed_steps_per_s)


def shape_label(shape: tuple) -> str:
    """A `cost_shape` in words: 'ddpg, batch_size 32, actor_hidden 400-300, ...'."""
    def said(value):
        return "-".join(map(str, value)) if isinstance(value, tuple) else str(value)

    return ", ".join(said(v) if field == "algorithm" else f"{field} {said(v)}"
                     for field, v in shape)


def production_rates(rows: list[Progress], device_kind: str = "cpu"
                     ) -> list[tuple[tuple, Rate, tuple[str, ...]]]:
    """The speed the stored groups of `rows` were made at, per compute shape and model of
    `device_kind`: (shape, `measured_rate` of that shape's rows on that model, the
    experiments with groups there), by shape in order of first appearance, then fastest
    model first. Groups run beside other work count as they ran: it is the production's
    own speed, not a benchmark's."""
    shapes = list(dict.fromkeys(r.shape for r in rows))
    table = []
    for shape in shapes:
        alike = [r for r in rows if r.shape == shape]
        for rate in measured_rates(alike, device_kind):
            names = tuple(r.name for r in alike
                          if any(_kind(g) == device_kind and _model(g) == rate.model
                                 for g in r.groups))
            table.append((shape, rate, names))
    return table


# What results/ may hold in all: the repository carries every committed result, and a
# fresh clone must stay small enough to fetch and build the book from.
RESULTS_LIMIT_BYTES = 100_000_000


def projected_bytes(rows: list[Progress]) -> int | None:
    """What the results of `rows` (one profile's) will take once every declared trial is
    stored: each experiment at its own stored size per trial (the final networks'
    parameters and the metrics both grow with the trials), one with nothing stored at the
    mean size per trial of those with some, less their networks' share where it will keep
    none. None when no row has anything stored."""
    def sized(row):
        return row.trials_stored > 0 and row.bytes_stored > 0

    if not any(sized(r) for r in rows):
        return None
    trials = sum(r.trials_stored for r in rows if sized(r))
    mean = sum(r.bytes_stored for r in rows if sized(r)) / trials
    networks = sum(r.network_bytes for r in rows if sized(r)) / trials

    def per_trial(row):
        if sized(row):
            return row.bytes_stored / row.trials_stored
        return mean if row.keeps_networks else mean - networks

    return round(sum(per_trial(r) * r.trials_declared for r in rows))


def size_line(by_profile: dict[str, list[Progress]]) -> str:
    """One line: what the current results of these rows take, and what they will take once
    complete (`projected_bytes`, profile by profile: a pilot trial is far smaller than a
    full one), against `RESULTS_LIMIT_BYTES`."""
    rows = [r for profile_rows in by_profile.values() for r in profile_rows]
    stored = sum(r.bytes_stored for r in rows)
    line = f"results: {stored / 1e6:.1f} MB stored under the current configs"
    projected = {p: projected_bytes(profile_rows) for p, profile_rows in by_profile.items()}
    total = stored
    if any(b is not None for b in projected.values()) and not all(r.complete for r in rows):
        total = sum(b or 0 for b in projected.values())  # a projection >= what is stored
        line += (f", about {total / 1e6:.0f} MB once every declared trial is (each "
                 "experiment at its size per trial, or its profile's mean less the networks "
                 "it will not keep)")
        # A profile with nothing stored has no size per trial to project from: say so
        # rather than count it as nothing.
        unknown = [p for p, b in projected.items() if b is None]
        if unknown:
            line += f" and more for {', '.join(unknown)} (nothing stored there yet)"
    limit = f"{RESULTS_LIMIT_BYTES / 1e6:.0f} MB"
    return line + (f"; the limit is {limit}" if total <= RESULTS_LIMIT_BYTES
                   else f"; OVER the limit of {limit}")


def remaining_seed_steps(rows: list[Progress]) -> int:
    """The seed-steps that `rows` still have to train, all together."""
    return sum(r.remaining_seed_steps for r in rows)


def rate_for(row: Progress, rows: list[Progress], model: str,
             known: tuple[Progress, ...] = ()) -> tuple[Rate | None, str]:
    """The rate to estimate `row`'s groups at, and where it comes from: the experiment's
    own stored groups on this CPU model; else those of the experiments of its compute
    shape (`progress.cost_shape`) among the suite's and `known` (other profiles' rows) on
    this model; else those of its shape on another model, scaled to this one
    (`model_ratio`); else all of the suite's on this model; else the slowest model that
    ran the suite (never a hopeful guess); else none. Only the first three keep their
    slowest group (`Rate.at_slowest`): the groups they pool cost alike per step."""
    own = measured_rate([row], "cpu", model)
    if own is not None:
        return own, f"{row.name}'s own groups on this CPU"
    # A variant benchmarked beside the reference on this CPU: the rate of the reference's
    # compute shape here, times the measured ratio (a sum tree or a head costs what no
    # pool of other shapes can know).
    measured = throughput.variant_ratio(row.name, model)
    if measured is not None and measured[1] != row.name:
        factor, reference = measured
        ref_row = next((r for r in (*rows, *known) if r.name == reference), None)
        alike = [r for r in (*rows, *known) if ref_row is not None and r.shape == ref_row.shape]
        ref_rate = measured_rate(alike, "cpu", model)
        if ref_rate is not None:
            return (_without_slowest(_scaled(ref_rate, factor, model)),
                    f"the groups of {reference}'s batch size and networks on this CPU, times "
                    f"{factor:.2f}, this agent's speed beside {reference}'s "
                    "(benchmarks/variant_throughput.py)")
    if row.shape:
        alike = [r for r in (*rows, *known) if r.shape == row.shape]
        same = measured_rate(alike, "cpu", model)
        if same is not None:
            return same, "the groups of experiments of its batch size and networks on this CPU"
        scaled = _scaled_from_other_model(alike, [*rows, *known], model)
        if scaled is not None:
            return scaled
    # Groups of every shape pooled: their slowest one is slow for its shape, not for this
    # host, so these rates carry no slowest group (`Rate.at_slowest` is then the pool).
    suite = measured_rate(rows, "cpu", model)
    if suite is not None:
        return _without_slowest(suite), "the suite's groups on this CPU, of every batch size and network"
    others = measured_rates(rows)
    if others:
        return (_without_slowest(others[-1]),
                f"the suite's groups on the slowest CPU that ran them ({others[-1].model})")
    return None, "no stored group"


def _speed(rate: Rate) -> float:
    """The rate that compares two models: the learning one where there is one."""
    return rate.learning_steps_per_s or rate.seed_steps_per_s


def model_ratio(rows: list[Progress], model: str, other: str) -> tuple[float, int] | None:
    """How fast `model` ran against `other` on the compute shapes both ran: the smallest
    per-shape ratio of their `measured_rate`s (a host slower on some shapes than others
    is priced at its worst), and how many shapes gave it. None where they share none."""
    ratios = []
    for shape in dict.fromkeys(r.shape for r in rows):
        alike = [r for r in rows if r.shape == shape]
        here, there = measured_rate(alike, "cpu", model), measured_rate(alike, "cpu", other)
        if here is not None and there is not None:
            ratios.append(_speed(here) / _speed(there))
    return (min(ratios), len(ratios)) if ratios else None


def _scaled(rate: Rate, factor: float, model: str) -> Rate:
    def times(value):
        return None if value is None else value * factor

    return dataclasses.replace(
        rate, model=model, seed_steps_per_s=rate.seed_steps_per_s * factor,
        learning_steps_per_s=times(rate.learning_steps_per_s),
        slowest_seed_steps_per_s=times(rate.slowest_seed_steps_per_s),
        slowest_learning_steps_per_s=times(rate.slowest_learning_steps_per_s))


def _scaled_from_other_model(alike: list[Progress], rows: list[Progress], model: str
                             ) -> tuple[Rate, str] | None:
    """A shape not run on `model` but run on another: that model's rate for the shape,
    scaled by `model_ratio` between the two, the slowest such estimate where several
    models ran it. A batch-256 shape and a five-physics-step one cost several times a
    batch-32 step each, so the suite's pooled rate on `model` misprices them; the same
    shape elsewhere, scaled, keeps the shape's cost. None where no model gives one."""
    best = None
    for other in measured_rates(alike):
        ratio = model_ratio(rows, model, other.model)
        if ratio is None:
            continue
        factor, shapes = ratio
        rate = _scaled(other, factor, model)
        if best is None or rate.seed_steps_per_s < best[0].seed_steps_per_s:
            best = (rate, f"the groups of experiments of its batch size and networks on "
                          f"{other.model}, times {factor:.2f}, the slowest ratio of this CPU "
                          f"to that one over the {shapes} shape(s) both ran")
    return best


def _without_slowest(rate: Rate) -> Rate:
    return dataclasses.replace(rate, slowest_seed_steps_per_s=None,
                               slowest_learning_steps_per_s=None)


def hours_left(rows: list[Progress], model: str, known: tuple[Progress, ...] = ()) -> float:
    """The hours that `rows` still have to train on a CPU of `model`: each experiment's
    remaining learning seed-steps at its own `rate_for` (`Rate.seconds_for`), summed. One rate pooled over every row
    would price a batch-32 experiment at the speed of batch-256 ones."""
    seconds = 0.0
    for row in rows:
        if row.remaining_seed_steps:
            rate, _ = rate_for(row, rows, model, known)
            if rate is None:
                raise ValueError(f"rows: no stored group on any CPU, so {row.name}'s "
                                 f"remaining time has no rate to be priced at")
            seconds += rate.seconds_for(row.remaining_seed_steps,
                                        row.remaining_learning_seed_steps)
    return seconds / 3600


def summary_line(rows: list[Progress], profile: str, known: tuple[Progress, ...] = ()) -> str:
    """One line: trials stored of those declared, and the seed-steps that remain, with the
    hours they take on each CPU model that ran these rows, fewest first (`hours_left`:
    each experiment at the rate of its own groups, else of its compute shape's among these
    rows and `known`, other profiles' rows, else of the suite's there). Ordered by those
    hours, not by the models' pooled rates: a model that ran the slow experiments fast
    may be the quicker one for what remains even with the lower rate overall."""
    stored = sum(r.trials_stored for r in rows)
    declared = sum(r.trials_declared for r in rows)
    remaining = remaining_seed_steps(rows)
    done = sum(r.complete for r in rows)
    line = (f"{profile}: {done} of {len(rows)} experiments complete, {stored} of {declared} "
            f"trials stored, {remaining:,} seed-steps to train")
    rates = measured_rates(rows)
    if rates and remaining:
        hours = sorted((hours_left(rows, r.model, known), r.model) for r in rates)
        line += (" (about " + "; ".join(f"{h:.1f} h on the CPU {model}" for h, model in hours)
                 + ", each experiment at the speed of its own stored groups there, else of "
                   "those of its batch size and networks there or, scaled, on another CPU, "
                   "else of the suite's)")
    return line
