"""Declared experiments and their results: the registry (experiments.yaml), declared
analyses, the checksummed results store, trial ranges and their locks, the runner, cluster
jobs and their status tables, plans, progress and the rates it estimates with, manifests
(the one reader of a device record) and throughput records. `loading.run_or_load` is the
door from a chapter to a result.

May import: `ddpg.agents`, `ddpg.training` and `tasks`; nothing of the CLI or the book.
"""
