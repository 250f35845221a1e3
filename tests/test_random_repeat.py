"""The random_repeat option: uniform exploring actions held for a zeta-distributed number of steps."""
from __future__ import annotations

import numpy as np
import pytest

from agents import DDPG, DDPGConfig

OBS = np.zeros((6, 5), dtype=np.float32)


def _agent(**fields) -> DDPG:
    cfg = DDPGConfig(**{"actor_hidden": (8,), "critic_hidden": (8,), "batch_size": 16, "noise": "none",
                        "random_repeat": 0.0, **fields})
    return DDPG(5, -np.ones(3), np.ones(3), cfg, device="cpu", seed=4)


def _runs(column: np.ndarray) -> list[int]:
    """Lengths of the runs of equal consecutive rows of one env's actions."""
    lengths, count = [], 1
    for before, after in zip(column, column[1:]):
        if np.array_equal(before, after):
            count += 1
        else:
            lengths.append(count)
            count = 1
    return lengths + [count]


def _actions(agent: DDPG, steps: int) -> np.ndarray:
    return np.stack([agent.act_batch(OBS, explore=True) for _ in range(steps)])  # (steps, envs, act_dim)


def test_every_step_uniform_comes_in_held_runs_no_longer_than_the_cap():
    agent = _agent(random_eps=1.0, random_repeat=1.5, random_repeat_max=6)
    actions = _actions(agent, 300)
    runs = [r for env in range(OBS.shape[0]) for r in _runs(actions[:, env])]
    assert max(runs) == 6  # the cap, reached: zeta(1.5) gives 6 or more about one time in four
    assert 1 in runs
    assert 2.0 < np.mean(runs) < 5.0
    # Each held action is a uniform draw, not the policy's (the policy's is one fixed action here).
    policy = agent.act_batch(OBS, explore=False)[0]
    assert not np.any(np.all(actions == policy, axis=-1))


def test_without_the_option_uniform_steps_last_one_step():
    actions = _actions(_agent(random_eps=1.0), 200)
    assert max(r for env in range(OBS.shape[0]) for r in _runs(actions[:, env])) == 1


def test_policy_steps_come_between_runs_started_by_the_same_eps_draws():
    plain, held = _agent(random_eps=0.1), _agent(random_eps=0.1, random_repeat=2.0)
    policy = plain.act_batch(OBS, explore=False)[0]
    a_plain, a_held = _actions(plain, 400), _actions(held, 400)
    uniform_plain = ~np.all(a_plain == policy, axis=-1)
    uniform_held = ~np.all(a_held == policy, axis=-1)
    # One epsilon draw per env and step in both, so the first uniform actions come at the same step,
    # in the same envs, with the same values (the held run's duration is drawn after them).
    first = uniform_plain.any(axis=1).argmax()
    assert first == uniform_held.any(axis=1).argmax()
    np.testing.assert_array_equal(uniform_plain[first], uniform_held[first])
    np.testing.assert_array_equal(a_plain[first], a_held[first])
    # Held runs make more of the steps uniform (about 0.2 at mu = 2 and a cap of 20, against 0.1).
    assert 0.06 < uniform_plain.mean() < 0.14
    assert 0.15 < uniform_held.mean() < 0.35


def test_an_episode_end_lets_go_of_a_held_action():
    agent = _agent(random_eps=1.0, random_repeat=1.1, random_repeat_max=1000)
    first = agent.act_batch(OBS, explore=True)
    left = agent.held_uniform.left.copy()
    ended = np.array([0, 3])
    agent.reset_noise(ended)
    assert np.all(agent.held_uniform.left[ended] == 0)
    np.testing.assert_array_equal(np.delete(agent.held_uniform.left, ended), np.delete(left, ended))
    after = agent.act_batch(OBS, explore=True)
    # Rows still held keep their action; the ended rows drew new ones.
    still = np.flatnonzero(left > 0)
    still = still[~np.isin(still, ended)]
    np.testing.assert_array_equal(after[still], agent.held_uniform.action[still])
    assert not np.any(np.all(after[ended] == first[ended], axis=-1))


def test_a_single_env_holds_too():
    agent = _agent(random_eps=1.0, random_repeat=1.5, random_repeat_max=6)
    actions = np.stack([agent.act(OBS[0], explore=True) for _ in range(200)])
    runs = _runs(actions)
    assert max(runs) == 6 and np.mean(runs) > 2.0


def test_a_state_dict_resumes_the_held_actions_exactly():
    agent = _agent(random_eps=0.3, random_repeat=1.5)
    _actions(agent, 37)
    state = agent.state_dict()
    resumed = _agent(random_eps=0.3, random_repeat=1.5)
    resumed.load_state_dict(state)
    np.testing.assert_array_equal(_actions(resumed, 50), _actions(agent, 50))


def test_a_state_dict_saved_before_the_first_exploring_step_loads():
    # A checkpoint during learning_starts: the collector's uniform actions never touched the agent.
    state = _agent(random_eps=0.3, random_repeat=1.5).state_dict()
    resumed = _agent(random_eps=0.3, random_repeat=1.5)
    resumed.load_state_dict(state)
    assert resumed.act_batch(OBS, explore=True).shape == (6, 3)


@pytest.mark.parametrize("fields,message", [
    ({"random_eps": 0.1, "random_repeat": 1.0}, "random_repeat must be 0 .off. or a zeta exponent above 1"),
    ({"random_eps": 0.1, "random_repeat": -2.0}, "random_repeat must be 0 .off. or a zeta exponent above 1"),
    ({"random_eps": 0.0, "random_repeat": 2.0}, "give random_eps above 0"),
    ({"random_eps": 0.1, "random_repeat": 2.0, "random_repeat_max": 0}, "random_repeat_max must be positive"),
])
def test_bad_settings_are_refused(fields, message):
    with pytest.raises(ValueError, match=message):
        DDPGConfig(**fields)
