"""Learning: the shared Q' and bandit networks, model directories, and the trainers.

The only layer that imports torch."""
