"""The offline, reward-free datasets the Rust learners train on (``src/data.rs``).

``collect(env, kind="full", seed=0, ...)`` returns the dataset that the lab's learners of that
profile and seed train on (the profile's ``[data]`` section with the given keys set, exactly as
``urlab reproduce --set data.KEY=VALUE``), as a dict of numpy arrays under the names offline-RL
code uses, one entry per transition ``(s, a, s')`` in collection order:

* ``observations``: ``int64 (N,)``, the state index ``s`` (``one_hot=True``: ``float64 (N, S)``,
  the lab's one-hot observation over all cells);
* ``actions``: ``int64 (N,)`` in the lab's order (0 stay, 1 up, 2 down, 3 left, 4 right);
* ``next_observations``: like ``observations``, for ``s'``;
* ``terminals``: ``bool (N,)``, all False: the lab's MDP is continuing (a terminal 'T' cell is
  absorbing, its self-loops are in the data) and its learners bootstrap through every
  transition;
* ``timeouts``: ``bool (N,)``, True on the last transition of each collected episode (kinds with
  episodes: ``random-walk``, ``expert``, ``drop-action`` of a random walk; all False otherwise).

Kinds (``[data] kind``): ``full`` (every action of every free state once: the expected dataset
of a uniform behaviour policy, as in the paper's Appendix G), ``random-walk`` (``size``
transitions of uniform-random episodes of ``episode_len`` steps from uniform free starts),
``expert`` (the same under the ``epsilon``-greedy optimal policy of the goal task ``goal``),
``drop-action`` (``base`` without every transition of ``action``), ``file`` (the CSV ``path`` of
``s,a,next[,episode]``). Collection is seeded by ``seed`` alone (stream ``data/collect``).
"""

import numpy as np

from . import _core
from ._arrays import gamma_of

KINDS = ("full", "random-walk", "expert", "drop-action", "file")


def collect(env, kind="full", seed=0, gamma=0.99, profile=None, one_hot=False, **keys):
    """The dataset of ``kind`` on ``env`` for run seed ``seed`` (see the module doc); ``keys``
    are further ``[data]`` keys (``size``, ``episode_len``, ``epsilon``, ``goal``, ``base``,
    ``action``, ``path``), ``profile`` a built-in profile name or a profile file."""
    if kind is not None and kind not in KINDS:
        raise ValueError(f"dataset kind {kind} is not implemented (kinds: {', '.join(KINDS)})")
    sets = [] if kind is None else [f"data.kind={kind}"]
    for k, v in keys.items():
        v = str(v) if not isinstance(v, str) else v
        sets.append(f"data.{k}={v}")
    s, a, s2, ends = _core.dataset(env, int(seed), gamma_of(gamma), profile, sets)
    if one_hot:
        eye = np.eye(env.n_states)
        obs, next_obs = eye[s], eye[s2]
    else:
        obs, next_obs = s, s2
    return {
        "observations": obs,
        "actions": a,
        "next_observations": next_obs,
        "terminals": np.zeros(len(s), dtype=bool),
        "timeouts": ends,
    }
