"""Section 5's training protocol, checkpoints, and the cache of trained models that notebooks and CLI share."""
