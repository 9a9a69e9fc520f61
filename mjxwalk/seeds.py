"""The one range every seed takes: ``config.seed`` and every command's ``--seed`` flag.

Its own module, below both ``config`` and ``cli``, so that neither imports the other for it.
"""

#: ``jax.random.PRNGKey`` takes a 32-bit seed.
SEED_LIMIT = 2**32
SEED_RANGE = "[0, 2**32)"
