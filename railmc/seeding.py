"""Seeds: the one check of a user's seed, and the one derivation of child seeds.

A study's case, the command line's ``infer`` and the sensitivity analysis all derive the
seed of each random draw as ``SeedSequence(root, spawn_key=key)``, so that a draw depends
only on the root seed and on what it is for, never on where or when it runs.
"""
from __future__ import annotations

import numbers

import numpy as np

__all__ = ["PURPOSES", "CHANNEL_NOISE_KEY", "LINE_SEGMENT_KEY", "POSTERIOR_DRAWS_KEY", "SENSITIVITY_KEY",
           "check_seed", "as_generator", "child_seed", "describe_seed"]

#: Each random draw of an inference has its own stream; ``"design"`` is a level's (the points of its property
#: draws under a ``"lhs"`` or ``"sobol"`` study design), keyed with test index 0;
#: ``"profile"`` a case's own actual profile (``[profile] vary = true``).
PURPOSES = {"noise": 0, "properties": 1, "ce": 2, "roundoff": 3, "posterior": 4, "design": 5, "profile": 6}
# The first spawn keys of draws that are not one case's: each a block clear of the others and of every study
# case's (level, test, purpose) keys. Their values are what past results were drawn with: never change them.
#: First key of the noise of each channel other than the paper's sensor (:func:`railmc.add_noise`): 1000 + i.
CHANNEL_NOISE_KEY = 1000
#: First key of a line's segments' posterior draws (:func:`railmc.infer_line`): 7000 + the segment's index.
LINE_SEGMENT_KEY = 7000
#: Key of an inference's posterior draws (:func:`railmc.infer`'s ``samples``): ``(key, 0)`` the data's and the
#: prior's perturbations, ``(key, 1)`` the vehicle and track of each draw.
POSTERIOR_DRAWS_KEY = 8000
#: First key of the sensitivity analysis's own draws, clear of every study case's (level, test) keys.
SENSITIVITY_KEY = 2**20


def check_seed(seed, name: str = "seed"):
    """A seed as an int >= 0 or a :class:`numpy.random.SeedSequence`; TypeError/ValueError otherwise."""
    if isinstance(seed, np.random.SeedSequence):
        return seed
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral):
        raise TypeError(f"{name} must be an int >= 0 or a numpy.random.SeedSequence, got {seed!r} "
                        f"({type(seed).__name__})")
    if int(seed) < 0:
        raise ValueError(f"{name} must be an int >= 0 or a numpy.random.SeedSequence, got {seed!r}")
    return int(seed)


def as_generator(seed) -> np.random.Generator:
    """A numpy Generator from an int >= 0, a SeedSequence, or a Generator (used as it is)."""
    if isinstance(seed, np.random.Generator):
        return seed
    return np.random.default_rng(check_seed(seed))


def child_seed(root, *key: int) -> np.random.SeedSequence:
    """The seed of one draw: ``SeedSequence(root, spawn_key=key)`` (a SeedSequence root extends its key)."""
    root = check_seed(root, "root seed")
    if isinstance(root, np.random.SeedSequence):
        return np.random.SeedSequence(root.entropy, spawn_key=tuple(root.spawn_key) + tuple(key))
    return np.random.SeedSequence(root, spawn_key=tuple(int(k) for k in key))


def describe_seed(seed) -> str:
    """A seed as text for a dataset's attributes."""
    if isinstance(seed, np.random.SeedSequence):
        return f"SeedSequence(entropy={seed.entropy!r}, spawn_key={tuple(seed.spawn_key)!r})"
    return str(seed)
