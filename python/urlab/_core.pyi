"""Type stubs of the native module ``urlab._core`` (the Rust crate behind ``urlab``).

Conventions: states are all cells, ``s = row * cols + col``; actions 0 stay, 1 up, 2 down,
3 left, 4 right; ``P`` has shape ``(S*A, S)``, row ``s*A + a``; rewards are state rewards on
arrival; ``M^pi = P (I - gamma P_pi)^{-1}`` with rows summing to ``1/(1-gamma)``. Every urlab
error raises ``ValueError`` with the command line's message; a panic raises ``RuntimeError``.
"""

from typing import List, Optional, Tuple, Union

import numpy as np
import numpy.typing as npt

F64 = npt.NDArray[np.float64]

N_ACTIONS: int
ACTION_NAMES: List[str]
GAMMA_MAX_Q_STAR: float
RNI_SEED: int
VERSION: str

class Env:
    """A deterministic gridworld MDP with one state per cell (walls included, never visited)."""

    @staticmethod
    def four_room(slip: Optional[Union[str, float]] = None) -> "Env":
        """The 11x11 four-room map of Touati & Ollivier (2021): 121 states, 68 free cells.
        ``slip``: "none" (default), "sps1999" (intended 2/3, each other move 1/9), "frozenlake"
        (intended and each perpendicular 1/3), "aima" (intended 0.8, perpendicular 0.1 each) or
        a probability p as text (intended 1 - p, each other move p/3); stay is deterministic."""
    @staticmethod
    def from_map(text: str, slip: Optional[Union[str, float]] = None) -> "Env":
        """An ASCII map: '#' wall, ' ' or '.' free, 'T' terminal (absorbing), 'S' start (at most
        one); rows of equal length, enclosed by walls, at most 1600 cells. ValueError names
        the row and column of a fault."""
    @staticmethod
    def from_spec(spec: str, slip: Optional[Union[str, float]] = None) -> "Env":
        """A map spec as --map takes it: "four-room", "four-room:N" or a map file path."""
    @staticmethod
    def from_map_file(path: str, slip: Optional[Union[str, float]] = None) -> "Env":
        """A map file (errors name the file)."""
    @property
    def slip(self) -> str:
        """The slip preset ("none", "sps1999", "frozenlake", "aima" or p)."""
    @property
    def deterministic(self) -> bool: ...
    def successors(self, s: int, a: int) -> List[Tuple[int, float]]:
        """The successor distribution of (s, a): [(next state, probability)]."""
    @property
    def n_states(self) -> int:
        """S, every cell of the map (121 on the four-room map)."""
    @property
    def n_actions(self) -> int:
        """A = 5: stay, up, down, left, right."""
    @property
    def rows(self) -> int: ...
    @property
    def cols(self) -> int: ...
    @property
    def map(self) -> str:
        """The map as text ('#', ' ', 'T', 'S'), one line per row."""
    @property
    def start(self) -> Optional[int]:
        """The start cell 'S', or None (starts are uniform over free cells)."""
    @property
    def fingerprint(self) -> str:
        """The map's fingerprint (the results tables' map_fingerprint column)."""
    @property
    def P(self) -> F64:
        """Dense transition matrix, shape (S*A, S), row s*A + a (0/1 entries; wall and terminal
        rows are self-loops)."""
    @property
    def next_states(self) -> npt.NDArray[np.int64]:
        """next[s, a], the intended successor of (s, a) (without slip), shape (S, A)."""
    @property
    def free(self) -> npt.NDArray[np.bool_]:
        """Free-cell mask, shape (S,)."""
    @property
    def free_states(self) -> npt.NDArray[np.int64]:
        """Indices of the free states, ascending."""
    @property
    def terminal(self) -> npt.NDArray[np.bool_]:
        """Terminal-cell mask, shape (S,)."""

class Scorer:
    """The exact truth (Q*, optimal actions, J*, J(uniform)) of tasks, computed once."""

    def __init__(self, env: Env, names: List[str], rewards: F64, gamma: float) -> None: ...
    @property
    def n_tasks(self) -> int: ...
    @property
    def gamma(self) -> float: ...
    def score(self, policies: F64) -> Tuple[F64, F64]:
        """(accuracy (T,), normalised return (T,)) of a policy (S, A) or one per task (T, S, A)."""
    def reference_returns(self) -> Tuple[F64, F64]:
        """(J*, J(uniform)) per task."""

def successor_measure(env: Env, pi: F64, gamma: float) -> F64:
    """M^pi = P (I - gamma P_pi)^{-1}, shape (S*A, S)."""
def v_pi(env: Env, pi: F64, r: F64, gamma: float) -> F64:
    """V^pi, shape (S,)."""
def q_pi(env: Env, pi: F64, r: F64, gamma: float) -> F64:
    """Q^pi = M^pi r, shape (S, A)."""
def q_star(env: Env, r: F64, gamma: float) -> F64:
    """Q*, shape (S, A), certified."""
def optimal_actions(q: F64) -> F64:
    """1.0 where Q*(s,a) >= max_a' Q*(s,a') - 1e-6 (1 + |max|), else 0.0; shape (S, A)."""
def optimal_q_and_actions(env: Env, r: F64, gamma: float) -> Tuple[F64, npt.NDArray[np.bool_]]:
    """(Q*, the lab's optimal-action mask): tolerance 2 (B + rounding), B the certified bound."""
def occupancy_lp(env: Env, r: F64, gamma: float) -> Tuple[float, F64]:
    """(value, occupancy (S, A)) of the occupancy LP; value = (1 - gamma) mu^T V*."""
def optimality_tol(max_q: float) -> float:
    """1e-6 (1 + |max_q|)."""
def goal_suite(env: Env, profile: Optional[str] = None) -> Tuple[str, List[str], F64, str]:
    """(suite name, task names, rewards (T, S), fingerprint)."""
def rni_suite(env: Env, profile: Optional[str] = None) -> Tuple[str, List[str], F64, str]:
    """(suite name, task names, rewards (T, S), fingerprint)."""
def read_suite(env: Env, path: str, name: str) -> Tuple[str, List[str], F64, str]: ...
def dataset(
    env: Env, seed: int, gamma: float, profile: Optional[str] = None, sets: List[str] = ...
) -> Tuple[npt.NDArray[np.int64], npt.NDArray[np.int64], npt.NDArray[np.int64], npt.NDArray[np.bool_]]:
    """(s, a, s', episode end) of every transition of the profile's [data] dataset."""
def score_into_table(
    policies: F64,
    name: str,
    suite: str,
    table: str,
    profile: str,
    gamma: float,
    seed: int,
    out: str,
    fingerprint: Optional[str] = None,
    map: Optional[str] = None,
) -> Tuple[str, List[Tuple[str, str]], F64, F64]:
    """(table path, the record's (column, value) pairs, accuracy (T,), normalised return (T,))."""
