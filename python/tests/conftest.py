"""Shared fixtures: the repository root and the urlab CLI binary.

The CLI is ``$URLAB_BIN`` or ``<repo>/target/release/urlab``. Tests that need it skip when it is
absent, unless ``URLAB_REQUIRE_CLI=1`` (set by .ci/run), where its absence is a failure.
"""

import os
import pathlib
import subprocess

import numpy as np
import pytest

REPO = pathlib.Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def repo():
    return REPO


@pytest.fixture(scope="session")
def cli():
    path = pathlib.Path(os.environ.get("URLAB_BIN", REPO / "target" / "release" / "urlab"))
    if not path.is_file():
        if os.environ.get("URLAB_REQUIRE_CLI") == "1":
            pytest.fail(f"the urlab CLI is not at {path} (build it with cargo build --release)")
        pytest.skip(f"the urlab CLI is not at {path}")

    def run(*args, check=True):
        p = subprocess.run([str(path), *map(str, args)], capture_output=True, text=True, cwd=REPO)
        if check and p.returncode != 0:
            raise AssertionError(f"urlab {' '.join(map(str, args))} failed: {p.stderr}")
        return p

    return run


def random_map(rng, rows, cols, wall_p=0.25, terminal=False):
    """A random enclosed map with at least one free cell (optionally a terminal and a start)."""
    grid = np.full((rows, cols), "#")
    inner = rng.random((rows - 2, cols - 2)) >= wall_p
    inner[rng.integers(rows - 2), rng.integers(cols - 2)] = True
    grid[1:-1, 1:-1] = np.where(inner, " ", "#")
    free = np.argwhere(grid == " ")
    if terminal and len(free) >= 2:
        i, j = rng.choice(len(free), size=2, replace=False)
        grid[tuple(free[i])] = "T"
        grid[tuple(free[j])] = "S"
    return "\n".join("".join(r) for r in grid)


def random_policy(rng, s, a=5, sparse=True):
    """A random stochastic policy, some rows deterministic."""
    pi = rng.random((s, a)) ** 3
    if sparse:
        det = rng.random(s) < 0.3
        pi[det] = np.eye(a)[rng.integers(a, size=det.sum())]
    return pi / pi.sum(axis=1, keepdims=True)
