"""What the appendix's forensics compute from stored results and policies: how deep actors
sit in their tanh's flat tails, which critic units are dead and where the critic ranks
actions, and what the remedies change over a whole run.

Part of `ddpg.book`: nothing outside the book imports it.
"""
