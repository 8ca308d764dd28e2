"""Gymnasium environments over the lab's MDP (requires ``gymnasium``).

* Observation space ``Discrete(S)``: the state index ``s = row * cols + col`` over all cells
  (walls are never visited); action space ``Discrete(5)``: 0 stay, 1 up, 2 down, 3 left,
  4 right. Transitions follow ``env.P`` exactly (a move into a wall stays; under a slip
  preset the successor is drawn from ``P[s*5 + a]`` with the seeded ``np_random``).
* ``reset``: the map's start cell 'S' if it has one, else a uniformly random free cell (from
  the seeded ``np_random``).
* Reward: the state reward ``reward[s']`` on arrival (default all zeros: reward-free; pass a
  task's row, e.g. ``urlab.tasks.goal().rewards[k]``).
* ``terminated`` when arriving at a terminal 'T' cell; ``truncated`` after ``max_episode_steps``
  steps (default 200). The lab itself is continuing (it never ends an episode); these are
  Gymnasium's episodic conventions on the same transitions.
* ``info``: ``{"row": r, "col": c}``. ``self.P`` is ``env.P``; ``self.urlab_env`` the ``urlab.Env``.
"""

import numpy as np

try:
    import gymnasium
    from gymnasium import spaces
except ImportError as e:  # pragma: no cover
    raise ImportError("urlab.gym needs gymnasium: pip install gymnasium") from e

from . import _core


class GridEnv(gymnasium.Env):
    """A gridworld of the lab as a Gymnasium environment (see the module doc)."""

    metadata = {"render_modes": ["ansi"]}

    def __init__(self, env=None, reward=None, max_episode_steps=200, render_mode=None):
        self.urlab_env = _core.Env.four_room() if env is None else env
        n = self.urlab_env.n_states
        self.P = self.urlab_env.P
        self._next = self.urlab_env.next_states
        self._deterministic = self.urlab_env.deterministic
        self._free = self.urlab_env.free_states
        self._terminal = self.urlab_env.terminal
        if reward is None:
            reward = np.zeros(n)
        reward = np.asarray(reward, dtype=np.float64)
        if reward.shape != (n,) or not np.all(np.isfinite(reward)):
            raise ValueError(f"reward has shape {reward.shape}, expected ({n},) of finite numbers")
        self.reward = reward
        if max_episode_steps is not None and int(max_episode_steps) < 1:
            raise ValueError("max_episode_steps must be at least 1 (or None)")
        self.max_episode_steps = max_episode_steps
        self.observation_space = spaces.Discrete(n)
        self.action_space = spaces.Discrete(_core.N_ACTIONS)
        self.render_mode = render_mode
        self._state = None
        self._steps = 0

    @classmethod
    def from_map(cls, text, slip=None, **kwargs):
        """A Gymnasium environment over the map ``text`` ('#' wall, ' ' free, 'T', 'S'), under
        the slip preset ``slip`` (default deterministic)."""
        return cls(_core.Env.from_map(text, slip), **kwargs)

    def _info(self):
        r, c = divmod(int(self._state), self.urlab_env.cols)
        return {"row": r, "col": c}

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        start = self.urlab_env.start
        if start is None:
            start = int(self._free[self.np_random.integers(len(self._free))])
        self._state = int(start)
        self._steps = 0
        return self._state, self._info()

    def step(self, action):
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        if not self.action_space.contains(action):
            raise ValueError(f"action {action!r} is not in Discrete(5)")
        if self._deterministic:
            nxt = int(self._next[self._state, int(action)])
        else:
            row = self.P[self._state * _core.N_ACTIONS + int(action)]
            nxt = int(self.np_random.choice(len(row), p=row))
        self._state = nxt
        self._steps += 1
        terminated = bool(self._terminal[nxt])
        truncated = self.max_episode_steps is not None and self._steps >= self.max_episode_steps
        return nxt, float(self.reward[nxt]), terminated, bool(truncated), self._info()

    def render(self):
        rows = self.urlab_env.map.splitlines()
        r, c = divmod(int(self._state), self.urlab_env.cols) if self._state is not None else (-1, -1)
        out = []
        for i, line in enumerate(rows):
            out.append("".join("A" if (i, j) == (r, c) else ch for j, ch in enumerate(line)))
        return "\n".join(out) + "\n"


class FourRoomEnv(GridEnv):
    """The four-room map (11x11, 68 free cells) as a Gymnasium environment."""

    def __init__(self, reward=None, max_episode_steps=200, render_mode=None, slip=None):
        super().__init__(_core.Env.four_room(slip), reward, max_episode_steps, render_mode)
