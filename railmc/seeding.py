"""Random generators from the seeds users and studies pass around."""
from __future__ import annotations

import numpy as np


def as_generator(seed) -> np.random.Generator:
    """A numpy Generator from an int >= 0, a SeedSequence, or a Generator (used as it is)."""
    if isinstance(seed, np.random.Generator):
        return seed
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer, np.random.SeedSequence)):
        raise TypeError(f"seed must be an int, a numpy SeedSequence or Generator, got {type(seed).__name__}")
    if not isinstance(seed, np.random.SeedSequence) and seed < 0:
        raise ValueError(f"seed must be >= 0, got {seed}")
    return np.random.default_rng(seed)
