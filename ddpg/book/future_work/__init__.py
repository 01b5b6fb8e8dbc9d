"""The thesis's future work (its sections 5.2 and 6), run: what this book claims of each
variant before any of its results exist, and how those claims are decided.

Part of `ddpg.book`: nothing outside the book imports it.
"""
