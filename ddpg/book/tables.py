"""Tables and sentences for the book, computed from the code (never typed), and how the
book writes a number it computed (`whole`, `signed_whole`)."""
from __future__ import annotations

import re

import jax
import jax.numpy as jnp

from ddpg.agents import networks, noise
from ddpg.agents.config import DDPGConfig

def whole(x: float) -> str:
    """A return in whole units, never "-0": a sparse reward's returns sit just below zero
    (an actor that does almost nothing pays a little action cost), and "-0" next to "0"
    would read as a difference that is not there."""
    return f"{int(round(float(x)))}"


def signed_whole(x: float) -> str:
    """A difference of returns in whole units with its sign ("+452", "-12"), and a plain
    "0" where it rounds to nothing: "+0" or "-0" would claim a direction that is not there."""
    n = int(round(float(x)))
    return f"{n:+d}" if n else "0"


def shown_difference(a: float, b: float, digits: int = 0) -> float:
    """a - b as the reader can check it: from a and b rounded to the `digits` the book
    prints them with, so that "570 (+417)" beside 153 never reads +416."""
    return round(float(a), digits) - round(float(b), digits)


def counted(n: int, noun: str, plural: str | None = None) -> str:
    """A count with its noun in the right number: "1 trial", "3 trials", "0 trials"."""
    return f"{n} {noun if n == 1 else plural or noun + 's'}"


def k_of_n(k: int, n: int) -> str:
    """"4 of its 10", "all 10 of its", "none of its 10": how many of a group, said as a
    sentence says it (never "10 of its 10")."""
    return f"all {n} of its" if k == n and n > 1 else "none of its " + str(n) if k == 0 \
        else f"{k} of its {n}"


def agree(n: int, singular: str, plural: str) -> str:
    """The word of the two that agrees with a count: agree(1, "holds", "hold") is "holds"."""
    return singular if n == 1 else plural


def of_trials(flags, between: str = " of ") -> str:
    """How many of a run's trials a per-trial flag holds for, as "4 of 10" (a sentence) or,
    with ``between="/"``, "4/10" (a table's cell): a count, not a share, so that a run with 2
    of its 10 trials stored does not read "100%"."""
    flags = [bool(f) for f in flags]
    return f"{sum(flags)}{between}{len(flags)}"


# (row label of the thesis's Table 4.1, config field, note)
TABLE_4_1_ROWS = [
    ("Minibatch size m", "batch_size", ""),
    ("Policy learning rate", "actor_learning_rate", "step size for Adam"),
    ("Critic learning rate", "critic_learning_rate", "step size for Adam"),
    ("Policy weight decay", "actor_weight_decay", ""),
    ("Critic weight decay", "critic_weight_decay", "L2 cost for each parameter"),
    ("Target update rate tau", "target_update_rate", ""),
    ("Replay memory size", "replay_capacity", "older transitions are discarded"),
    ("Exploration noise sigma", "noise_sigma", ""),
    ("Exploration noise reversion rate theta", "noise_theta", ""),
    ("Exploration noise time step dt", "noise_dt", "not in the thesis: the author's code"),
    ("Reward discount gamma", "discount", ""),
    ("Warm-up time", "warmup_steps", "time steps until training starts"),
    ("Policy final layer U(+-x)", "actor_final_init", "not in the thesis: the author's code"),
    ("Critic final layer U(+-x)", "critic_final_init", "not in the thesis: the author's code"),
    ("Last step of an episode", "time_limit", "not in the thesis: the author's code"),
]


def show_tables_whole() -> None:
    """Have the chapter's tables shown whole. What a notebook shows of a DataFrame, pandas
    cuts short by default: a cell's text at 50 characters and a long table's middle rows,
    each replaced by "...". The book's tables are its evidence (file and line of the
    author's code, each curve's sentence, every run's status), so nothing is cut."""
    import pandas as pd

    for option in ("display.max_colwidth", "display.max_rows", "display.max_columns"):
        pd.set_option(option, None)
    try:
        from IPython import get_ipython
    except ImportError:  # no IPython: nothing displays a table here
        return
    shell = get_ipython()
    if shell is not None:  # a kernel: what glue and a cell's output draw a table with
        shell.display_formatter.formatters["text/html"].for_type(pd.DataFrame, one_header_row)


def one_header_row(frame) -> str:
    """A DataFrame's HTML with its named index as the first column under one header row.
    pandas puts an index's name on a second header row of empty cells, which reads as an
    empty row at the top of the table."""
    if not any(name is not None for name in frame.index.names):
        return frame._repr_html_()
    return frame.reset_index().to_html(index=False, na_rep="")  # class "dataframe", as pandas


# What Markdown (with MyST's dollar maths) would read as markup in a sentence.
_MARKUP = re.compile(r"([\\`*_\[\]<>|~$&])")


def prose(sentence: str):
    """A computed sentence, to glue and paste with {glue:md} as plain running text.

    myst-nb sets a pasted {glue:text} value in bold, which suits a number and makes a
    computed paragraph a block of bold; pasted as Markdown, with every character Markdown
    would read as markup escaped, it reads as the text around it."""
    from IPython.display import Markdown

    return Markdown(_escape(sentence))


def prose_with_head(head: str, rest: str):
    """Like `prose`, with `head` in bold: a caption's note whose first words (the profile
    and trial count) should stand out, and whose explanation should not."""
    from IPython.display import Markdown

    return Markdown(f"**{_escape(head)}**{_escape(rest)}")


def labelled_notes(notes: list[tuple[str, str, str]]):
    """The caption notes of a figure with several experiments, as Markdown: each as
    "label: **head**rest", so that every panel's profile and trial count is in its caption
    (a partial result beside a complete one is then plain to see)."""
    from IPython.display import Markdown

    if not notes:
        raise ValueError("notes: expected at least one (label, head, rest), got none")
    # Each note opens a sentence: its label takes a capital ("The thesis's networks: ..."),
    # unless its first word is a name as written ("dm_control's", "DDPG").
    def opening(label):
        first = label.split(" ", 1)[0]
        return label if "_" in first or first != first.lower() else label[:1].upper() + label[1:]
    return Markdown(" ".join(f"{_escape(opening(label))}: {prose_with_head(head, rest).data}"
                             for label, head, rest in notes))


def _escape(text: str) -> str:
    return _MARKUP.sub(r"\\\1", text)


# The thesis's own words for the noise's variance, quoted (its continuous-time formula), never
# computed here: the table sets the variance of the process as stepped beside it.
THESIS_NOISE_VARIANCE = "0.13"


def table_4_1(config: DDPGConfig | None = None) -> list[tuple[str, object, str]]:
    """Rows (hyperparameter, value, note) of Table 4.1, read from the config."""
    config = config or DDPGConfig()
    rows = []
    for label, field, note in TABLE_4_1_ROWS:
        if field == "noise_theta":
            var = noise.ou_stationary_variance(config.noise_sigma, config.noise_theta,
                                               config.noise_dt)
            # The implementation chapter says why the two differ.
            note = (f"stationary noise variance {var:.3f} as stepped here "
                    f"(the thesis: {THESIS_NOISE_VARIANCE})")
        rows.append((label, getattr(config, field), note))
    return rows


def parameter_counts(config: DDPGConfig | None = None, observation_size: int = 4) -> dict:
    """Parameters of each network, read from the initialised Haiku modules."""
    config = config or DDPGConfig()
    obs, act = jnp.zeros((1, observation_size)), jnp.zeros((1, 1))
    actor = networks.make_actor(config.actor_hidden)
    critic = networks.make_critic(config.critic_hidden)
    a_params, _ = actor.init(jax.random.PRNGKey(0), obs, True)
    c_params, _ = critic.init(jax.random.PRNGKey(0), obs, act, True)
    layers = lambda p: {name: sum(int(v.size) for v in layer.values()) for name, layer in p.items()}
    return {"actor": networks.count_parameters(a_params), "critic": networks.count_parameters(c_params),
            "actor_layers": layers(a_params), "critic_layers": layers(c_params)}


# Where the thesis is silent or ambiguous, the defaults follow its author's public code:
# GitHub SimonRamstedt/ddpg at commit 8071dcf (2016-05-16), the commit nearest the thesis.
AUTHORS_COMMIT = "8071dcf"
# (topic, what the thesis says, the author's code: file:line and what it does, config fields)
AUTHORS_CODE_ROWS = [
    ("Exploration noise",
     "M <- theta M + N(0, sigma); sigma 0.2, theta 0.15; "
     f"'overall noise variance {THESIS_NOISE_VARIANCE}'",
     "ddpg.py:54-55: noise_var.assign_sub(ou_theta * noise_var - N(0, ou_sigma)), once per "
     "action; reset every episode (ddpg.py:53, 137)",
     ("noise_dt",)),
    ("Final layers",
     "'The layers are initialized with small random weights'",
     "ddpg_nets_dm.py:25-26: policy U(+-3e-3); ddpg_nets_dm.py:47-48: critic U(+-3e-4); "
     "hidden layers U(+-1/sqrt(fan-in)) (lines 7-10)",
     ("actor_final_init", "critic_final_init")),
    ("Where the action enters the critic",
     "Figure 4.2: at the second layer",
     "ddpg_nets_dm.py:55: h1a = concat(h1, act), into the second layer",
     ("critic_action_layer",)),
    ("The episode's last step",
     "silent ('we used constant episode lengths')",
     "run.py:81: term = (t >= t_max) or term; ddpg.py:85: target = r where term, else "
     "r + gamma Q'",
     ("time_limit",)),
    ("Critic weight decay",
     "'L2 cost for each parameter' 1e-2",
     "ddpg.py:90: ql2 * tf.nn.l2_loss(var) over every critic variable, i.e. 0.01 sum(w^2) / 2",
     ("critic_weight_decay",)),
]

# What the author's code did that the thesis does not describe and that belongs to his
# other tasks or to his memory's details: named in the book, not reproduced.
AUTHORS_CODE_NOT_REPRODUCED = [
    ("Actions scaled by 2 before clipping",
     "run.py:31: env.step(np.clip(sc * a + c, l, h)) with sc = high - low = 2 for [-1, 1]"),
    ("An extra action cost -0.1 a^2 added to every reward",
     "ddpg.py:171-172: ra = -0.1 * mean(a^2); rint = external_reward + ra"),
    ("His own environments at 0.05 s per step, 200-step episodes",
     "run.py:50, 68: doublelink.DoubleLinkEnv, t_max = 200"),
    ("The memory stores pi(s) + M unclipped; only the environment gets it clipped",
     "ddpg.py:56, 140-152: act_expl = act_test + noise, stored as self.action; run.py:31 "
     "clips the action env.step gets"),
    ("The memory never samples an episode's very last transition and marks the one before "
     "it as terminal",
     "replay_memory.py:46-59: an index i is refused when terminals[i]; t2 = terminals[i + 1]"),
]


def _value_text(config, field: str) -> str:
    value = getattr(config, field)
    if field == "noise_dt":
        var = noise.ou_stationary_variance(config.noise_sigma, config.noise_theta, value)
        lag_one = 1.0 - config.noise_theta * value
        return f"noise_dt = {value:g}: variance {var:.3f}, lag-one correlation {lag_one:.2f}"
    if field == "time_limit":
        return {"terminal": "time_limit = terminal: y = r on the last step",
                "bootstrap": "time_limit = bootstrap: y = r + gamma Q' on the last step"}[value]
    return f"{field} = {value:g}" if isinstance(value, float) else f"{field} = {value}"


def authors_code_table(config: DDPGConfig | None = None) -> list[tuple[str, str, str, str]]:
    """Rows (topic, thesis, author's code at 8071dcf, this book) with this book's values
    read from the config."""
    config = config or DDPGConfig()
    return [(topic, thesis, code, "; ".join(_value_text(config, f) for f in fields))
            for topic, thesis, code, fields in AUTHORS_CODE_ROWS]


_NUMERIC = re.compile(r"^[-+]?[\d,.]+(?:/\d+|%)?$")


def html_table(rows: list[dict[str, str]], css: str = "outcome-table"):
    """Rows of strings as an HTML table without an index, for a chapter to glue: a pandas
    index puts its name on a row of its own and centres long labels in a narrow column."""
    import html as html_lib

    from IPython.display import HTML

    if not rows:
        raise ValueError("rows: expected at least one row, got none")
    head = list(rows[0])
    lines = [f'<table class="{css}"><thead><tr>'
             + "".join(f"<th>{html_lib.escape(h)}</th>" for h in head) + "</tr></thead><tbody>"]
    for row in rows:
        cells = []
        for h in head:
            text = str(row[h])
            # A count, share or return is set right, words left.
            css = ' class="num"' if _NUMERIC.match(text) else ""
            cells.append(f"<td{css}>{html_lib.escape(text)}</td>")
        lines.append("<tr>" + "".join(cells) + "</tr>")
    lines.append("</tbody></table>")
    return HTML("".join(lines))
