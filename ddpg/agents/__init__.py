"""The algorithms: configurations (Table 4.1 as defaults), networks, losses, noise, the
replay memory, and DDPG (Algorithm 2) and DQN (Algorithm 1) as pure functions over one
state pytree, behind one interface (`agent.Agent`). README.md maps each line of the
thesis's algorithms to its function.

May import: jax, haiku, optax; nothing of the rest of `ddpg`, nothing of `tasks`.
"""
