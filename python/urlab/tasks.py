"""Downstream reward functions (state rewards ``r(s+)``), as numpy arrays with names.

* ``goal()``: one task per free cell, ``r = 1`` at the goal, 0 elsewhere (the episode does
  not end at the goal).
* ``rni()``: the committed random-network-indicator suite (50 tasks from seed ``RNI_SEED``):
  ``+1`` on the 20% of free cells where a frozen random MLP over the cell's normalised
  coordinates is highest, ``-1`` on the 20% where it is lowest, 0 elsewhere.

On the four-room map these are exactly ``tasks/goal.csv`` and ``tasks/rni.csv``. With
``profile="quick"`` (or any profile) the profile's evenly spaced subset is returned, the suite
its rows are scored on. ``Suite.fingerprint`` is the ``goal_fingerprint`` / ``rni_fingerprint``
of the results tables.
"""

from dataclasses import dataclass
from typing import List

import numpy as np

from . import _core

RNI_SEED = _core.RNI_SEED


@dataclass(frozen=True)
class Suite:
    """A named task suite: ``rewards[k]`` is task ``k``'s state reward, shape ``(T, S)``."""

    name: str
    names: List[str]
    rewards: np.ndarray
    fingerprint: str

    def __len__(self):
        return len(self.names)


def _suite(out):
    name, names, rewards, fp = out
    return Suite(name=name, names=list(names), rewards=rewards, fingerprint=fp)


def _env(env):
    return _core.Env.four_room() if env is None else env


def goal(env=None, profile=None):
    """The goal suite on ``env`` (default the four-room map)."""
    return _suite(_core.goal_suite(_env(env), profile))


def rni(env=None, profile=None):
    """The committed RNI suite on ``env`` (default the four-room map)."""
    return _suite(_core.rni_suite(_env(env), profile))


def read_csv(path, env=None, name="custom"):
    """A suite CSV file (header ``task,0,...,S-1``, then a name and ``r(s)`` per row)."""
    return _suite(_core.read_suite(_env(env), str(path), name))


def from_rewards(rewards, names=None, name="custom"):
    """A suite from a ``(T, S)`` reward array (names default to ``task_000`` ...)."""
    rewards = np.asarray(rewards, dtype=np.float64)
    if rewards.ndim != 2:
        raise ValueError(f"task rewards have shape {rewards.shape}, expected (T, S)")
    if names is None:
        names = [f"task_{k:03}" for k in range(rewards.shape[0])]
    return Suite(name=name, names=list(names), rewards=rewards, fingerprint="")
