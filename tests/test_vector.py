"""The native vector env (arm_mj.env.vector) against N single envs and Gymnasium's
SyncVectorEnv: the same episodes, seeds, autoreset, infos and errors.

Gymnasium 1.4 has no checker for vector envs (utils.env_checker.check_env takes a
gym.Env), so the checks it makes for single envs are made here by hand, with its
own data_equivalence and data_shares_objects.
"""

import io
import warnings

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import data_equivalence
from gymnasium.utils.passive_env_checker import data_shares_objects
from gymnasium.vector import AutoresetMode, SyncVectorEnv

import arm_mj  # noqa: F401  (registers the ids)
from arm_mj.env.gym_env import ArmReachEnv
from arm_mj.env.models import assets_dir
from arm_mj.env.physics import DivergenceWarning
from arm_mj.env.registration import GENERIC_ID, env_id
from arm_mj.env.vector import ArmReachVectorEnv

IDS = [env_id(m, mode) for m in ("two_link", "three_link") for mode in ("kinematic", "position", "torque")]
KINEMATIC_ATOL = 1e-12
"""numpy's trigonometry against MuJoCo's quaternions; the dynamic modes are compared exactly"""


class SingleArms:
    """N single envs driven as the vector env's arms: arm i reset with seed + i, then
    reset() on the step each episode ends (Gymnasium's same-step autoreset)."""

    def __init__(self, name, num_envs, **kwargs):
        self.envs = [gym.make(name, **kwargs) for _ in range(num_envs)]

    def reset(self, seed):
        pairs = [env.reset(seed=seed + i) for i, env in enumerate(self.envs)]
        return np.stack([obs for obs, _ in pairs]), [info for _, info in pairs]

    def step(self, actions):
        observations, rewards, terminated, truncated, infos, finals = [], [], [], [], [], []
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DivergenceWarning)
            for env, action in zip(self.envs, actions):
                obs, reward, term, trunc, info = env.step(action)
                final = None
                if term or trunc:
                    final = (obs, info)
                    obs, info = env.reset()
                for out, value in zip((observations, rewards, terminated, truncated, infos, finals),
                                      (obs, reward, term, trunc, info, final)):
                    out.append(value)
        return np.stack(observations), np.array(rewards), np.array(terminated), np.array(truncated), infos, finals


def assert_same(a, b, atol=0.0, where="data"):
    """a equals b in structure, dtype and value: exactly, or within atol for floats (NaN equals NaN)."""
    assert type(a) is type(b), f"{where}: {type(a)} != {type(b)}"
    if isinstance(a, dict):
        assert a.keys() == b.keys(), f"{where}: keys {sorted(a)} != {sorted(b)}"
        for key in a:
            assert_same(a[key], b[key], atol, f"{where}[{key!r}]")
    elif isinstance(a, (tuple, list)):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            assert_same(x, y, atol, f"{where}[{i}]")
    elif isinstance(a, np.ndarray):
        assert (a.shape, a.dtype) == (b.shape, b.dtype), f"{where}: {a.shape} {a.dtype} != {b.shape} {b.dtype}"
        if a.dtype == object:
            for i, (x, y) in enumerate(zip(a, b)):
                assert_same(x, y, atol, f"{where}[{i}]")
        elif atol and a.dtype.kind == "f":
            np.testing.assert_allclose(a, b, rtol=0, atol=atol, err_msg=where)
        else:
            np.testing.assert_array_equal(a, b, err_msg=where)
    else:
        assert a == b, f"{where}: {a} != {b}"


def assert_matches_singles(vec_out, single_out, atol):
    """One vector step (or reset) against the single envs' results, arm by arm."""
    if len(vec_out) == 2:  # reset
        (obs, infos), (s_obs, s_infos) = vec_out, single_out
        s_finals = [None] * len(s_infos)
    else:
        obs, rewards, terminated, truncated, infos = vec_out
        s_obs, s_rewards, s_terminated, s_truncated, s_infos, s_finals = single_out
        assert_same(rewards, s_rewards.astype(np.float64), atol, "rewards")
        assert_same(terminated, s_terminated, 0, "terminated")
        assert_same(truncated, s_truncated, 0, "truncated")
    assert_same(obs, s_obs, atol, "obs")
    for key in s_infos[0]:
        assert_same(infos[key], np.array([info[key] for info in s_infos]), atol, f"infos[{key!r}]")
        assert infos[f"_{key}"].all()
    ended = np.array([final is not None for final in s_finals])
    if not ended.any():
        assert "final_obs" not in infos and "final_info" not in infos
        return
    assert_same(infos["_final_obs"], ended, 0, "_final_obs")
    assert_same(infos["_final_info"], ended, 0, "_final_info")
    for i in np.flatnonzero(ended):
        final_obs, final_info = s_finals[i]
        assert_same(infos["final_obs"][i], final_obs, atol, f"final_obs[{i}]")
        for key, value in final_info.items():
            assert infos["final_info"][f"_{key}"][i]
            assert_same(infos["final_info"][key][i:i + 1], np.array([value]), atol, f"final_info[{key!r}][{i}]")
    assert not infos["final_info"]["_distance"][~ended].any()


def make_sync(name, num_envs, **kwargs):
    return gym.make_vec(name, num_envs=num_envs, vectorization_mode="sync",
                        vector_kwargs={"autoreset_mode": AutoresetMode.SAME_STEP}, **kwargs)


def run_against_references(name, num_envs, steps, seed, atol, action_scale=1.5, policy=None, **kwargs):
    """Step the vector env, N single envs and the SyncVectorEnv alike; return the vector steps."""
    vec = gym.make_vec(name, num_envs=num_envs, **kwargs)
    sync = make_sync(name, num_envs, **kwargs)
    singles = SingleArms(name, num_envs, **kwargs)
    out = vec.reset(seed=seed)
    assert_matches_singles(out, singles.reset(seed), atol)
    assert_same(out, sync.reset(seed=seed), atol, "sync reset")
    rng = np.random.default_rng(seed)
    obs, history = out[0], []
    for t in range(steps):
        if policy is None:
            actions = rng.uniform(-action_scale, action_scale, vec.action_space.shape).astype(np.float32)
        else:
            actions = policy(obs)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DivergenceWarning)
            out = vec.step(actions)
            sync_out = sync.step(actions)
        assert_matches_singles(out, singles.step(actions), atol)
        assert_same(out, sync_out, atol, f"sync step {t}")
        obs = out[0]
        history.append(out)
    return history


def test_every_registered_id_has_the_vector_entry_point():
    for name in IDS + [GENERIC_ID]:
        assert gym.spec(name).vector_entry_point == "arm_mj.env.vector:ArmReachVectorEnv"


@pytest.mark.parametrize("name", IDS)
def test_make_vec_builds_ours_by_default_and_sync_on_request(name):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        vec = gym.make_vec(name, num_envs=4)
    single = gym.make(name)
    n = single.action_space.shape[0]
    assert isinstance(vec, ArmReachVectorEnv) and isinstance(vec, gym.vector.VectorEnv)
    assert vec.num_envs == 4 and vec.spec.id == name and vec.render_mode is None
    assert vec.metadata["autoreset_mode"] is AutoresetMode.SAME_STEP
    assert vec.max_episode_steps == single.spec.max_episode_steps == 100 * n
    assert vec.single_observation_space == single.observation_space
    assert vec.single_action_space == single.action_space
    assert (vec.observation_space.shape, vec.observation_space.dtype) == ((4, single.observation_space.shape[0]),
                                                                         np.float64)
    assert (vec.action_space.shape, vec.action_space.dtype) == ((4, n), np.float32)
    obs, infos = vec.reset(seed=0)
    assert obs.dtype == np.float64 and vec.observation_space.contains(obs)
    obs, reward, terminated, truncated, infos = vec.step(vec.action_space.sample())
    assert vec.observation_space.contains(obs)
    assert (reward.dtype, reward.shape, terminated.dtype, truncated.dtype) == (np.float64, (4,), np.bool_, np.bool_)
    assert {infos[k].dtype for k in ("on_goal", "is_success", "diverged")} == {np.dtype(bool)}
    assert (infos["hold"].dtype, infos["distance"].dtype) == (np.int64, np.float64)
    sync = gym.make_vec(name, num_envs=2, vectorization_mode="sync")
    assert isinstance(sync, SyncVectorEnv) and isinstance(sync.envs[0].unwrapped, ArmReachEnv)
    vec.close()
    sync.close()


def test_every_arm_and_mode_matches_single_envs_and_sync(arm_mode):
    """Two and a half short episodes of random (partly out-of-range) actions, across autoresets."""
    model, mode = arm_mode
    atol = KINEMATIC_ATOL if mode == "kinematic" else 0.0
    history = run_against_references(env_id(model, mode), 3, 75, seed=7, atol=atol, max_episode_steps=30,
                                     hold_steps=0)
    ends = sum(int((out[2] | out[3]).sum()) for out in history)
    assert ends >= 6  # every arm started at least two new episodes


def steer(n):
    """A damped least-squares policy that moves a kinematic arm's finger onto its goal, from observations."""

    def policy(obs):
        points = obs[:, : 2 * n].reshape(len(obs), n, 2)  # / R
        error = 2 * obs[:, 4 * n - 2 : 4 * n]  # (goal - finger) / R
        anchors = np.concatenate([np.zeros((len(obs), 1, 2)), points[:, :-1]], axis=1)
        lever = points[:, -1:, :] - anchors
        jac = np.stack([-lever[..., 1], lever[..., 0]], axis=1)  # (N, 2, n): d finger / d q
        inner = jac @ np.swapaxes(jac, 1, 2) + 1e-3 * np.eye(2)
        dq = np.swapaxes(jac, 1, 2) @ np.linalg.solve(inner, error[..., None])
        return np.clip(dq[..., 0] / 0.1, -1, 1).astype(np.float32)

    return policy


@pytest.mark.parametrize("model", ["two_link", "three_link"])
def test_kinematic_arms_steered_onto_the_goal_terminate_as_single_envs(model):
    n = 2 if model == "two_link" else 3
    history = run_against_references(env_id(model, "kinematic"), 4, 150, seed=3, atol=KINEMATIC_ATOL,
                                     policy=steer(n), max_episode_steps=60, hold_steps=3)
    successes = np.zeros(4, dtype=int)
    for obs, _, terminated, _, infos in history:
        successes += terminated
        for i in np.flatnonzero(terminated):
            final = infos["final_info"]
            assert final["is_success"][i] and final["hold"][i] == 4  # truncated too on the time limit's step
            assert infos["final_obs"][i][4 * n] == 1.0  # the true last observation: on the goal
            assert infos["hold"][i] == 0 and not infos["is_success"][i]  # the row is the next episode's first
    assert (successes >= 2).all(), successes


@pytest.mark.parametrize("mode", ["kinematic", "torque"])
@pytest.mark.parametrize("task_kwargs", [
    dict(goal_mode="moving"),
    dict(goal_mode="square", reward="tolerance"),
    dict(goal_mode="fixed", goal=(0.05, 0.1), velocities=True),
    dict(goal_mode="random", velocities=False, control_dt=0.05),
], ids=["moving", "tolerance", "fixed-velocities", "control_dt"])
def test_goal_modes_and_rewards_match_single_envs(mode, task_kwargs):
    atol = KINEMATIC_ATOL if mode == "kinematic" else 0.0
    run_against_references(env_id("two_link", mode), 3, 25, seed=1, atol=atol, max_episode_steps=10, **task_kwargs)


def test_the_generic_id_builds_any_arm_with_the_tutorial_time_limit():
    vec = gym.make_vec(GENERIC_ID, num_envs=2, model="three_link", mode="position")
    assert isinstance(vec, ArmReachVectorEnv) and vec.max_episode_steps == 300
    assert vec.single_action_space.shape == (3,)
    path = str(assets_dir() / "two_link.xml")  # a user's MJCF path goes the same way
    run_against_references(GENERIC_ID, 2, 12, seed=4, atol=0.0, model=path, mode="torque", max_episode_steps=5)


def test_reset_seeds_arm_i_with_seed_plus_i_and_takes_lists():
    name = "arm_mj/TwoLinkTorque-v0"
    vec = gym.make_vec(name, num_envs=3)
    singles = SingleArms(name, 3)
    obs, _ = vec.reset(seed=42)
    np.testing.assert_array_equal(obs, singles.reset(42)[0])
    assert vec.np_random_seed == (42, 43, 44)
    assert_same(vec.reset(seed=[42, 43, 44]), vec.reset(seed=42))
    # None keeps an arm's generator: arm 1 draws the episode after its seed-43 one.
    obs, _ = vec.reset(seed=[7, None, 9])
    for i, seed in ((0, 7), (2, 9)):
        np.testing.assert_array_equal(obs[i], singles.envs[i].reset(seed=seed)[0])
    np.testing.assert_array_equal(obs[1], singles.envs[1].reset()[0])
    unseeded = gym.make_vec(name, num_envs=3)
    first, _ = unseeded.reset()
    assert not np.array_equal(first, unseeded.reset()[0])
    with pytest.raises(ValueError, match="one per arm"):
        vec.reset(seed=[1, 2])


def test_steps_are_deterministic_and_never_share_returned_data():
    name = "arm_mj/ThreeLinkPosition-v0"
    envs = [gym.make_vec(name, num_envs=3, max_episode_steps=8) for _ in range(2)]
    previous = [env.reset(seed=5) for env in envs]
    assert data_equivalence(previous[0], previous[1], exact=True)
    rng = np.random.default_rng(0)
    for _ in range(20):
        actions = rng.uniform(-1, 1, (3, 3))
        outs = [env.step(actions) for env in envs]
        assert data_equivalence(outs[0], outs[1], exact=True)
        assert not data_shares_objects(outs[0], previous[0])
        previous = outs


def test_reset_mask_resets_only_those_arms_as_sync_does():
    name = "arm_mj/TwoLinkPosition-v0"
    vec, sync = gym.make_vec(name, num_envs=3), make_sync(name, 3)
    assert_same(vec.reset(seed=2), sync.reset(seed=2))
    rng = np.random.default_rng(2)
    for _ in range(4):
        actions = rng.uniform(-1, 1, (3, 2))
        assert_same(vec.step(actions), sync.step(actions))
    mask = np.array([True, False, True])
    assert_same(vec.reset(options={"reset_mask": mask}), sync.reset(options={"reset_mask": mask.copy()}))
    for _ in range(4):
        actions = rng.uniform(-1, 1, (3, 2))
        assert_same(vec.step(actions), sync.step(actions))
    with pytest.raises(ValueError, match="reset_mask"):
        vec.reset(options={"reset_mask": np.zeros(3, dtype=bool)})


def test_reset_options_place_every_arm():
    vec = gym.make_vec("arm_mj/TwoLinkKinematic-v0", num_envs=2)
    obs, info = vec.reset(seed=0, options={"goal": (0.19, 0.01), "joint_angles": [0.0, 0.0]})
    np.testing.assert_allclose(obs[:, :4], [[0.5, 0.0, 1.0, 0.0]] * 2, atol=1e-15)  # elbow, finger / R
    assert info["on_goal"].all() and info["distance"] == pytest.approx([0.01 * np.sqrt(2)] * 2)
    with pytest.raises(ValueError, match="contains NaN or infinity"):
        vec.reset(options={"joint_angles": [np.nan, 0.0]})


@pytest.mark.parametrize("mode", ["position", "torque"])
def test_a_diverged_arm_is_truncated_and_restarted_as_the_single_env(mode):
    name = env_id("two_link", mode)
    vec, singles = gym.make_vec(name, num_envs=3), SingleArms(name, 3)
    assert_matches_singles(vec.reset(seed=0), singles.reset(0), 0.0)
    actions = np.full((3, 2), 0.3)
    for _ in range(2):
        assert_matches_singles(vec.step(actions), singles.step(actions), 0.0)
    # A huge force on arm 1's shoulder, in both: its acceleration blows up within the step.
    vec.unwrapped._batch.bind("qfrc_applied")[1, 0] = 1e4
    singles.envs[1].unwrapped.physics.data.qfrc_applied[0] = 1e4
    with pytest.warns(DivergenceWarning, match=r"arm\(s\) \[1\] \(mjWARN_BADQACC\)"):
        out = vec.step(actions)
    assert_matches_singles(out, singles.step(actions), 0.0)
    _, _, terminated, truncated, infos = out
    assert truncated.tolist() == [False, True, False] and not terminated.any()
    assert infos["final_info"]["diverged"][1] and not infos["diverged"][1]
    for _ in range(5):  # the restarted arm goes on as the single env's next episode
        assert_matches_singles(vec.step(actions), singles.step(actions), 0.0)


def test_actions_are_checked_and_clipped():
    vec = gym.make_vec("arm_mj/TwoLinkTorque-v0", num_envs=3)
    vec.reset(seed=0)
    for shape in [(3, 3), (2,), (2, 2)]:
        with pytest.raises(ValueError, match="expected \\(3, 2\\)"):
            vec.step(np.zeros(shape))
    for arm, value in ((2, np.nan), (0, np.inf)):
        bad = np.zeros((3, 2))
        bad[arm, 1] = value
        with pytest.raises(ValueError, match=rf"arm\(s\) \[{arm}\]"):
            vec.step(bad)
    clipped = gym.make_vec("arm_mj/TwoLinkTorque-v0", num_envs=3)
    clipped.reset(seed=0)
    actions = np.random.default_rng(0).uniform(-4, 4, (3, 2))
    assert_same(vec.step(actions), clipped.step(np.clip(actions, -1, 1)))


def test_thread_count_does_not_change_results():
    envs = [ArmReachVectorEnv(5, "three_link", "torque", nthread=k, max_episode_steps=10) for k in (1, 2)]
    outs = [env.reset(seed=9) for env in envs]
    rng = np.random.default_rng(9)
    for _ in range(25):
        actions = rng.uniform(-1, 1, (5, 3))
        outs = [env.step(actions) for env in envs]
        assert_same(outs[0], outs[1])


def test_rendering_is_refused_clearly():
    with pytest.raises(ValueError, match="does not render"):
        gym.make_vec("arm_mj/TwoLinkTorque-v0", num_envs=2, render_mode="rgb_array")
    with pytest.raises(gym.error.ResetNeeded):
        gym.make_vec("arm_mj/TwoLinkTorque-v0", num_envs=2).step(np.zeros((2, 2)))


PLAIN = (dict, list, int, float, str, bool, type(None))


def assert_plain(value, where="state"):
    """Only plain Python in the state: what torch.load(weights_only=True) and JSON take."""
    assert isinstance(value, PLAIN), f"{where}: {type(value)}"
    if isinstance(value, dict):
        for key, item in value.items():
            assert isinstance(key, str), f"{where}: key {key!r}"
            assert_plain(item, f"{where}[{key!r}]")
    elif isinstance(value, list):
        for i, item in enumerate(value):
            assert_plain(item, f"{where}[{i}]")


def through_torch(state):
    torch = pytest.importorskip("torch")
    buffer = io.BytesIO()
    torch.save(state, buffer)
    buffer.seek(0)
    return torch.load(buffer, weights_only=True)


def check_resume(model, mode, save_at=17, steps=40, **kwargs):
    """Save at step `save_at`, resume a fresh env from it, and compare every later step exactly."""
    make = lambda: ArmReachVectorEnv(3, model, mode, max_episode_steps=15, **kwargs)  # noqa: E731
    env = make()
    env.reset(seed=11)
    actions = np.random.default_rng(5).uniform(-1.5, 1.5, (steps, 3, env.n)).astype(np.float32)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DivergenceWarning)
        for t in range(save_at):
            env.step(actions[t])
        saved = env.state_dict()
        expected = [env.step(a) for a in actions[save_at:]]
    assert_plain(saved)
    loaded = through_torch(saved)
    assert loaded == saved
    if mode != "kinematic":  # the rows are mj_getState's integration state
        data, row = mujoco.MjData(env._batch.model), np.empty(env._batch.nstate)
        for i in range(3):
            env._batch.get_data(i, data)
            mujoco.mj_getState(env._batch.model, data, row, mujoco.mjtState.mjSTATE_INTEGRATION)
            np.testing.assert_array_equal(row, env._batch.state[i])
    resumed = make()
    resumed.reset(seed=123)  # discarded, as the training loop's first reset is
    resumed.load_state_dict(loaded)
    assert resumed.state_dict() == saved
    assert resumed.np_random_seed == (11, 12, 13)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DivergenceWarning)
        got = [resumed.step(a) for a in actions[save_at:]]
    for t, (a, b) in enumerate(zip(got, expected)):
        assert_same(a, b, 0.0, f"step {save_at + t + 1}")
    ends = sum(int((out[2] | out[3]).sum()) for out in expected)
    assert ends >= 3 and any("final_obs" in out[4] for out in expected)  # episodes ended after the save
    return expected


def test_state_dict_resumes_bit_for_bit(arm_mode):
    check_resume(*arm_mode, hold_steps=1)


@pytest.mark.parametrize("mode", ["kinematic", "position", "torque"])
def test_state_dict_resumes_a_moving_goal_bit_for_bit(mode):
    check_resume("two_link", mode, goal_mode="moving")


def test_state_dict_before_any_reset_needs_a_reset_after_loading():
    env = ArmReachVectorEnv(2, "two_link", "torque")
    state = env.state_dict()
    assert state["needs_reset"] and state["seeds"] == [None, None]
    other = ArmReachVectorEnv(2, "two_link", "torque")
    other.reset(seed=0)
    other.load_state_dict(through_torch(state))
    with pytest.raises(gym.error.ResetNeeded):
        other.step(np.zeros((2, 2)))


@pytest.mark.parametrize("other, message", [
    (dict(num_envs=4), r"num_envs=3.*num_envs=4"),
    (dict(mode="position"), r"mode='torque'.*mode='position'"),
    (dict(model="three_link"), r"model='two_link'.*model='three_link'"),
    (dict(velocities=False), r"obs_size=11.*obs_size=9"),
    (dict(goal_mode="moving"), r"goal_mode='random'.*goal_mode='moving'"),
])
def test_load_state_dict_refuses_another_configuration(other, message):
    env = ArmReachVectorEnv(3, "two_link", "torque")
    env.reset(seed=0)
    state = env.state_dict()
    target = ArmReachVectorEnv(**{"num_envs": 3, "model": "two_link", "mode": "torque", **other})
    target.reset(seed=0)
    before = target.state_dict()
    with pytest.raises(ValueError, match=message):
        target.load_state_dict(state)
    assert target.state_dict() == before  # untouched
    with pytest.raises(ValueError, match="state_dict"):
        env.load_state_dict({"hold": []})
