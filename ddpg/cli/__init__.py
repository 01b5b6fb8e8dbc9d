"""The command line, ``python -m ddpg train|run|merge|analyse|status|plan|compact|cancel``,
with flags generated from the config dataclasses.

May import: `ddpg.agents`, `ddpg.training`, `ddpg.experiments` and `tasks`; not the book.
"""
