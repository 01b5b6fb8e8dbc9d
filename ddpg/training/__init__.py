"""Training runs: the run configuration, one loop per backend (`mjx_loop`: the whole run
as one compiled scan over the MJX twin, seeds side by side; `dm_control_loop`: the same
agent on dm_control's reference environment), the seed layout over devices, checkpoints,
what a run returns, and writing it to a folder.

May import: `ddpg.agents` and `tasks`; nothing of experiments, the CLI or the book.
"""
