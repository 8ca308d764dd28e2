"""The offline, reward-free datasets the Rust learners train on (``src/data.rs``).

``collect(env, kind="full", seed=0)`` returns a dict of numpy arrays under the names offline-RL
code uses, one entry per transition ``(s, a, s')``, in the order the Rust ``Dataset`` holds them:

* ``observations``: ``int64 (N,)``, the state index ``s`` (``one_hot=True``: ``float64 (N, S)``,
  the lab's one-hot observation over all cells);
* ``actions``: ``int64 (N,)`` in the lab's order (0 stay, 1 up, 2 down, 3 left, 4 right);
* ``next_observations``: like ``observations``, for ``s'``;
* ``terminals``: ``bool (N,)``, all False: the lab's MDP is continuing (a terminal 'T' cell is
  absorbing, its self-loops are in the data) and its learners bootstrap through every
  transition.

Kinds: ``full`` (every action of every free state once: the expected dataset of a uniform
behaviour policy, as in the paper's Appendix G). Any other kind raises ValueError.
"""

import numpy as np

from . import _core

KINDS = ("full",)


def collect(env, kind="full", seed=0, one_hot=False):
    """The dataset of ``kind`` on ``env`` (see the module doc)."""
    s, a, s2 = _core.dataset(env, str(kind), int(seed))
    s, a, s2 = s.astype(np.int64), a.astype(np.int64), s2.astype(np.int64)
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
    }
