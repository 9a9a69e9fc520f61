"""The deep-Q agent: Q-network, action selection, replay buffer, TD loss and exploration."""
