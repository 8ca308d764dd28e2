"""The lab's scorer (``src/score.rs``), from numpy.

* accuracy = mean over free states of the probability the policy puts on optimal actions
  (``Q*(s,a) >= max_a' Q*(s,a') - 1e-6 (1 + |max_a' Q*(s,a')|)``);
* normalised return = ``(J(pi) - J(unif)) / (J(pi*) - J(unif))``, ``J`` the mean over free
  start states of ``V``, computed exactly (at most 1, negative when worse than uniform, 1 when
  every policy is optimal).

Nothing is re-implemented here: the exact truth (``Q*``, optimal actions, ``J*``, ``J(unif)``)
and both scores come from the Rust crate.
"""

from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Dict, List, Optional

import numpy as np

from . import _core
from ._arrays import f64, gamma_of
from .tasks import Suite


@dataclass(frozen=True)
class Scores:
    """Per-task scores: ``accuracy[k]`` and ``normalised_return[k]`` for task ``names[k]``."""

    names: List[str]
    accuracy: np.ndarray
    normalised_return: np.ndarray
    #: Where ``score_into_table`` wrote the record, and the record's columns.
    path: Optional[str] = None
    record: Dict[str, str] = field(default_factory=dict)

    @property
    def mean_accuracy(self) -> float:
        return float(np.mean(self.accuracy))

    @property
    def mean_normalised_return(self) -> float:
        return float(np.mean(self.normalised_return))


def _suite_of(tasks):
    if isinstance(tasks, Suite):
        return tasks
    rewards = f64(tasks, "task rewards")
    if rewards.ndim == 1:
        rewards = rewards[None, :]
    return Suite(
        name="custom",
        names=[f"task_{k:03}" for k in range(rewards.shape[0])],
        rewards=rewards,
        fingerprint="",
    )


class Scorer:
    """The exact truth of ``tasks`` on ``env`` at ``gamma``, computed once; ``scorer(policy)``
    scores one policy ``(S, A)`` or one per task ``(T, S, A)``."""

    def __init__(self, env, tasks, gamma=0.99):
        suite = _suite_of(tasks)
        self.names = list(suite.names)
        self._core = _core.Scorer(env, self.names, f64(suite.rewards, "task rewards"), gamma_of(gamma))

    @property
    def n_tasks(self) -> int:
        return self._core.n_tasks

    def __call__(self, policy) -> Scores:
        acc, ret = self._core.score(f64(policy, "policy"))
        return Scores(names=self.names, accuracy=acc, normalised_return=ret)

    def reference_returns(self):
        """``(J*, J(unif))`` per task."""
        return self._core.reference_returns()


_CACHE: "OrderedDict[tuple, Scorer]" = OrderedDict()
_CACHE_SIZE = 8


def score(env, policy, tasks, gamma=0.99) -> Scores:
    """Scores ``policy`` (``(S, A)`` for every task, or ``(T, S, A)`` one per task) on ``tasks``
    (a ``Suite`` or a ``(T, S)`` reward array). The exact truth of the last few (map, tasks,
    gamma) is kept, so repeated scoring on one suite costs only the policies' evaluations."""
    suite = _suite_of(tasks)
    rewards = np.ascontiguousarray(f64(suite.rewards, "task rewards"))
    key = (env.map, rewards.shape, rewards.tobytes(), tuple(suite.names), gamma_of(gamma))
    scorer = _CACHE.get(key)
    if scorer is None:
        scorer = Scorer(env, suite, gamma)
        _CACHE[key] = scorer
        while len(_CACHE) > _CACHE_SIZE:
            _CACHE.popitem(last=False)
    else:
        _CACHE.move_to_end(key)
    return scorer(policy)


def score_into_table(
    policies,
    name,
    suite="goal",
    table="beyond",
    profile="default",
    gamma=0.99,
    seed=0,
    out="results/byo",
    map=None,
) -> Scores:
    """Scores ``policies`` (``(T, S, A)``, one per task of the profile's ``suite``, or ``(S, A)``)
    into a record of ``<out>/<table>.csv`` (``table`` is ``3``, ``4`` or ``beyond``), exactly as
    ``urlab score --policies FILE.npy --name NAME --suite SUITE`` does: same columns and
    provenance as the lab's own rows. ``suite`` is ``"goal"``, ``"rni"`` or a ``Suite`` (then
    its fingerprint must match the profile's suite). ``map`` is a map file (default four-room).
    """
    from . import tasks as _tasks

    fingerprint, names = None, None
    if isinstance(suite, Suite):
        fingerprint, names = suite.fingerprint or None, list(suite.names)
        suite = suite.name
    path, fields, acc, ret = _core.score_into_table(
        f64(policies, "policies"),
        str(name),
        str(suite),
        str(table),
        str(profile),
        gamma_of(gamma),
        int(seed),
        str(out),
        fingerprint,
        None if map is None else str(map),
    )
    if names is None and map is None and suite in ("goal", "rni"):
        names = getattr(_tasks, suite)(profile=profile).names
    return Scores(names=names or [], accuracy=acc, normalised_return=ret, path=path, record=dict(fields))
