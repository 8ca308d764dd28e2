"""urlab: an exact-MDP lab for unsupervised RL, from numpy.

Conventions (the README's Conventions section; the same as the Rust crate and CLI):

* States are all cells of the map, ``s = row * cols + col`` (walls are states that are never
  visited); ``env.n_states`` counts them all (121 on the four-room map, 68 of them free).
* Actions, in the paper's order: 0 stay, 1 up, 2 down, 3 left, 4 right. A move into a wall
  leaves the agent in place; dynamics are deterministic. ``env.P`` has shape ``(S*A, S)``,
  row ``s*A + a``.
* Rewards are state rewards ``r(s')`` received on arrival.
* Successor measure ``M^pi = P (I - gamma P_pi)^{-1}``, shape ``(S*A, S)``; every row sums to
  ``1/(1-gamma)``; ``Q^pi = M^pi r``.
* Optimal actions: ``Q*(s,a) >= max_a' Q*(s,a') - tol``; the lab's ``tol`` follows the certified
  error of ``Q*`` (``urlab.exact.optimal_actions``), equal on the committed suites up to gamma
  0.999 to the fixed ``1e-6 (1 + |max_a' Q*(s,a')|)`` (``urlab.exact.optimal_actions_of``).
* Accuracy: the mean over free states of the probability the policy puts on optimal actions.
* Normalised return: ``(J(pi) - J(unif)) / (J(pi*) - J(unif))``, ``J`` the mean over free start
  states of ``V``, computed exactly; 1 when every policy is optimal.

Every invalid input (wrong shape, rows not summing to 1, NaN, gamma outside (0, 1), a
malformed map) raises ``ValueError`` with the message the ``urlab`` command line prints.
"""

from . import _core
from ._core import Env, N_ACTIONS, ACTION_NAMES, VERSION
from . import exact, tasks, data
from ._score import Scores, Scorer, score, score_into_table

__version__ = VERSION

__all__ = [
    "Env",
    "N_ACTIONS",
    "ACTION_NAMES",
    "exact",
    "tasks",
    "data",
    "Scores",
    "Scorer",
    "score",
    "score_into_table",
    "__version__",
]
