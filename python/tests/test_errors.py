"""Bad input raises ValueError with the command line's message, never a crash."""

import numpy as np
import pytest

import urlab


@pytest.fixture
def env():
    return urlab.Env.four_room()


def test_bad_policies(env):
    u = urlab.exact.uniform_policy(env)
    with pytest.raises(ValueError, match=r"policy has shape 120x5, expected 121x5"):
        urlab.exact.successor_measure(env, u[:-1], 0.9)
    with pytest.raises(ValueError, match=r"policy has shape \(605,\), expected \(121, 5\)"):
        urlab.exact.successor_measure(env, u.ravel(), 0.9)
    bad = u.copy()
    bad[3] = [0.5, 0.5, 0.5, 0.0, 0.0]
    with pytest.raises(ValueError, match=r"state 3: probabilities sum to 1.5, not 1"):
        urlab.exact.successor_measure(env, bad, 0.9)
    bad = u.copy()
    bad[7, 2] = np.nan
    with pytest.raises(ValueError, match=r"state 7, action 2: probability NaN is not in \[0, 1\]"):
        urlab.exact.v_pi(env, bad, np.zeros(121), 0.9)
    with pytest.raises(ValueError, match="cannot be read as an array"):
        urlab.exact.successor_measure(env, "uniform", 0.9)


@pytest.mark.parametrize("gamma", [0.0, 1.0, -0.1, 1.5, float("nan")])
def test_bad_gamma(env, gamma):
    u = urlab.exact.uniform_policy(env)
    with pytest.raises(ValueError, match=r"invalid parameter mdp.gamma: must lie in \(0, 1\)"):
        urlab.exact.successor_measure(env, u, gamma)
    with pytest.raises(ValueError, match="mdp.gamma"):
        urlab.exact.q_star(env, np.zeros(121), gamma)


def test_bad_rewards(env):
    with pytest.raises(ValueError, match=r"reward has 120 entries, expected one per state \(121\)"):
        urlab.exact.q_star(env, np.zeros(120), 0.9)
    r = np.zeros(121)
    r[5] = np.inf
    with pytest.raises(ValueError, match="reward at state 5 is inf, not a finite number"):
        urlab.exact.q_star(env, r, 0.9)
    with pytest.raises(ValueError, match=r"reward has shape \(11, 11\)"):
        urlab.exact.q_star(env, np.zeros((11, 11)), 0.9)
    with pytest.raises(ValueError, match="above 0.9999999"):
        urlab.exact.q_star(env, np.zeros(121), 0.99999999)


def test_bad_maps_name_row_and_column():
    with pytest.raises(ValueError, match=r"map row 2, column 2: unknown character 'x'"):
        urlab.Env.from_map("###\n#x#\n###")
    with pytest.raises(ValueError, match="map row 3 has 2 characters, expected 3"):
        urlab.Env.from_map("###\n# #\n##")
    with pytest.raises(ValueError, match="map is empty"):
        urlab.Env.from_map("")


def test_bad_scoring_input(env):
    goal = urlab.tasks.goal()
    with pytest.raises(ValueError, match=r"policy array has 3 tasks \(shape \(3, 121, 5\)\)"):
        urlab.score(env, np.full((3, 121, 5), 0.2), goal)
    with pytest.raises(ValueError, match=r"task rewards have shape \(68, 120\)"):
        urlab.score(env, np.full((121, 5), 0.2), goal.rewards[:, :-1])
    with pytest.raises(ValueError, match="dataset kind bogus is not implemented"):
        urlab.data.collect(env, kind="bogus")
    with pytest.raises(ValueError, match="data.size"):
        urlab.data.collect(env, kind="random-walk", size=0)


def test_messages_equal_the_cli(cli, tmp_path):
    bad_map = tmp_path / "bad.txt"
    bad_map.write_text("###\n#x#\n###\n")
    p = cli("measure", "--map", bad_map, "--out", tmp_path / "m.csv", check=False)
    assert p.returncode == 2
    with pytest.raises(ValueError) as e:
        urlab.Env.from_map(bad_map.read_text())
    # The CLI prefixes the file name; the rest of the message is the same.
    assert str(e.value).replace("invalid input: ", "") in p.stderr
    with pytest.raises(ValueError) as e:
        urlab.Env.from_map_file(str(bad_map))
    assert f"urlab: {e.value}" == p.stderr.strip()
