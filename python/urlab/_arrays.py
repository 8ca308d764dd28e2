"""Input conversion shared by the wrappers: float64 numpy arrays, or ValueError."""

import numpy as np


def f64(x, what):
    """``x`` as a float64 numpy array; ValueError (naming ``what``) when it cannot be one."""
    try:
        return np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{what}: cannot be read as an array of float64 ({e})") from None


def gamma_of(gamma):
    """``gamma`` as a float; ValueError when it is not a number."""
    try:
        return float(gamma)
    except (TypeError, ValueError):
        raise ValueError(f"invalid parameter mdp.gamma: {gamma!r} is not a number") from None
