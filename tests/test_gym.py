"""The Gymnasium environment: API checks, seeding, the vector env against the simulator."""

from __future__ import annotations

import builtins
import dataclasses
import warnings

import numpy as np
import pytest

from rcnav.env.robot import RobotParams, SensorParams
from rcnav.env.simulator import (
    SimParams,
    Simulator,
    initial_state,
    read_sensors,
    sample_poses,
    step,
)
from rcnav.env.task import GoalDistance, time_limit
from rcnav.env.world import builtin_world_path, load_world
from rcnav.errors import ConfigError

gym = pytest.importorskip("gymnasium")
from gymnasium.utils.env_checker import check_env  # noqa: E402

from rcnav.gym import ENV_ID, INSTALL_HINT, GymnasiumMissing  # noqa: E402
from rcnav.gym.env import RoomNavEnv  # noqa: E402
from rcnav.gym.vector import RoomNavVectorEnv  # noqa: E402

# Braitenberg avoidance (steps/s) on the readings: wanders through doorways without a goal
W_AVOID = np.array(
    [[-300, 300], [-250, 200], [-120, 80], [0, 0], [0, 0], [80, -120], [200, -250], [300, -300]],
    dtype=float,
)
FAST = RobotParams(max_speed=3000.0)


def wander(obs: np.ndarray) -> np.ndarray:
    """Actions in [-1, 1] from observations (..., obs_dim)."""
    return np.clip((200.0 + obs[..., :8] @ W_AVOID) / 300.0, -1, 1).astype(np.float32)


def _check(env) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=env.render_mode is None)


@pytest.mark.parametrize("world", ["e1", "e2"])
def test_check_env_builtin_worlds(world):
    _check(gym.make(ENV_ID, world=world))


def test_check_env_user_world_warmup_rendered(tmp_path, two_room_text):
    path = tmp_path / "two.toml"
    path.write_text(two_room_text)
    env = gym.make(ENV_ID, world=str(path), start="warmup", true_room=True, render_mode="rgb_array")
    _check(env)
    obs, info = env.reset(seed=3)
    # readings, goal one-hot (2 goal rooms), true room one-hot (2 rooms)
    assert obs.shape == (12,) and obs[8:10].sum() == 1 and obs[10:12].sum() == 1
    assert info["warmup_obs"].shape[1] == 12 and len(info["warmup_obs"]) > 0
    assert obs[8:10][list(env.unwrapped.world.goal_rooms).index(info["goal"])] == 1
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8
    assert frame.std() > 0


def test_check_env_copy_of_builtin_world(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text(builtin_world_path("e1").read_text())
    _check(gym.make(ENV_ID, world=path, start="goal"))


def _rollout(env, seed: int, steps: int) -> tuple[np.ndarray, np.ndarray]:
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    seen, rewards = [obs], []
    for _ in range(steps):
        obs, r, term, trunc, _ = env.step(env.action_space.sample())
        seen.append(obs)
        rewards.append(r)
        if term or trunc:
            obs, _ = env.reset()
    return np.array(seen), np.array(rewards)


def test_same_seed_same_rollout():
    a = _rollout(RoomNavEnv("e1"), 7, 300)
    b = _rollout(RoomNavEnv("e1"), 7, 300)
    c = _rollout(RoomNavEnv("e1"), 8, 300)
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    assert not np.array_equal(a[0], c[0])


def test_reward_is_geodesic_progress(e1):
    env = RoomNavEnv(e1, collision_penalty=0.0, goal_bonus=0.0, progress_weight=1.0)
    obs, info = env.reset(seed=1, options={"room": 1, "goal": 3})
    st = env.core.state
    start_xy = st.pose[0, :2].copy()
    dist = e1.path_length(e1.route(1, 3), st.pose[0, :2])
    assert info["distance"] == pytest.approx(dist)
    for _ in range(50):
        before = e1.path_length(e1.route(int(st.room[0]), 3), st.pose[0, :2].copy())
        _, r, *_ = env.step(np.array([1.0, 0.9], dtype=np.float32))
        after = e1.path_length(e1.route(int(st.room[0]), 3), st.pose[0, :2])
        assert r == pytest.approx(before - after, abs=1e-9)
    assert info["time_limit"] == time_limit(e1, start_xy, e1.route(1, 3))


def test_goal_distance_matches_path_length(e2):
    dist = GoalDistance(e2)
    rng = np.random.default_rng(0)
    params = SimParams(e2)
    rooms = rng.choice(e2.room_ids, 20)
    xy = sample_poses(params, rooms, rng)[:, :2]
    goals = rng.choice(e2.goal_rooms, 20)
    want = [
        e2.path_length(e2.route(int(r), int(g)), p)
        for r, g, p in zip(rooms, goals, xy, strict=True)
    ]
    np.testing.assert_allclose(dist(xy, rooms, goals), want, rtol=1e-12)


def test_time_limit_rule():
    world = load_world("e1")
    robot = RobotParams()
    length = world.path_length([1, 4, 3], np.array([20.0, 100.0]))
    want = int(3 * length / (0.7 * robot.max_speed * robot.cm_per_step * robot.dt) + 20 / robot.dt)
    assert time_limit(world, np.array([20.0, 100.0]), [1, 4, 3], robot) == want


def _independent_rollout(world, seeds, actions):
    """Readings of envs seeded `seeds` (goal-room starts) on the pure batched simulator, with
    each env's start and noise drawn as documented: SeedSequence(seed).spawn(3) = (task, noise,
    supervisor); the task generator picks the room and pose, the noise comes in (256, 8) blocks."""
    params = SimParams(world)
    poses, noise = [], []
    for s in seeds:
        task_ss, noise_ss, _ = np.random.SeedSequence(s).spawn(3)
        task = np.random.default_rng(task_ss)
        room = int(task.choice(world.goal_rooms))
        poses.append(sample_poses(params, [room], task)[0])
        rng = np.random.default_rng(noise_ss)
        noise.append(np.concatenate([rng.standard_normal((256, 8)) for _ in range(3)]))
    noise = np.stack(noise, axis=1)  # (T, N, 8)
    pose = np.array(poses)
    state = initial_state(params, pose)
    out = [read_sensors(params, pose, noise[0])]
    for t, a in enumerate(actions):
        state, r = step(params, state, a.astype(np.float64).clip(-1, 1) * 300.0, noise[t + 1])
        out.append(r)
    return np.array(out)


def test_vector_env_is_the_batched_simulator(e1):
    n, steps = 3, 300  # past one noise block
    envs = RoomNavVectorEnv(n, world=e1, start="goal")
    obs, _ = envs.reset(seed=40)
    rng = np.random.default_rng(1)
    actions = rng.uniform(-1, 1, (steps, n, 2)).astype(np.float32)
    seen = [obs]
    for a in actions:
        obs, _, term, trunc, _ = envs.step(a)
        assert not (term | trunc).any()  # one episode each: nothing to reset
        seen.append(obs)
    seen = np.array(seen)
    want = _independent_rollout(e1, [40, 41, 42], actions)
    assert np.array_equal(seen[..., :8], want)


def test_vector_env_noise_free_equals_simulator(e2):
    quiet = SensorParams(noise=False)
    envs = RoomNavVectorEnv(4, world=e2, sensors=quiet)
    obs, _ = envs.reset(seed=5)
    sim = Simulator(e2, 4, sensors=quiet)
    r = sim.reset(pose=envs.core.state.pose.copy())
    assert np.array_equal(r, obs[:, :8])
    for _ in range(200):
        a = wander(obs)
        obs, _, term, trunc, _ = envs.step(a)
        r = sim.step(a.astype(np.float64) * 300.0)
        if (term | trunc).any():
            break
        assert np.array_equal(r, obs[:, :8])
        assert np.array_equal(sim.state.room, envs.core.state.room)


def _single_rollouts(world, seed, steps, **kw):
    env = RoomNavEnv(world, **kw)
    obs, _ = env.reset(seed=seed)
    seen, rewards, dones, reset_next = [obs], [], [], False
    for _ in range(steps):
        if reset_next:  # what next-step autoreset does
            obs, _ = env.reset()
            r, term, trunc = 0.0, False, False
        else:
            obs, r, term, trunc, _ = env.step(wander(obs))
        seen.append(obs)
        rewards.append(r)
        dones.append(term or trunc)
        reset_next = term or trunc
    return np.array(seen), np.array(rewards), np.array(dones)


def _vector_rollouts(world, n, seed, steps, **kw):
    envs = RoomNavVectorEnv(n, world=world, **kw)
    obs, _ = envs.reset(seed=seed)
    seen, rewards, dones = [obs], [], []
    for _ in range(steps):
        obs, r, term, trunc, _ = envs.step(wander(obs))
        seen.append(obs)
        rewards.append(r)
        dones.append(term | trunc)
    return np.array(seen), np.array(rewards), np.array(dones)


@pytest.mark.parametrize("start", ["random", "warmup"])
def test_single_env_is_the_vector_env_of_one_and_env_i(two_room_text, tmp_path, start):
    path = tmp_path / "two.toml"
    path.write_text(two_room_text)
    kw = {"robot": FAST, "start": start, "true_room": True}
    steps = 1000
    vec = _vector_rollouts(str(path), 3, 20, steps, **kw)
    assert vec[2].sum() >= 6  # episodes ended, so autoresets were compared too
    for i in range(3):
        one = _single_rollouts(str(path), 20 + i, steps, **kw)
        assert np.array_equal(one[0], vec[0][:, i])
        assert np.array_equal(one[1], vec[1][:, i])
        assert np.array_equal(one[2], vec[2][:, i])
    v1 = _vector_rollouts(str(path), 1, 21, steps, **kw)
    assert np.array_equal(v1[0][:, 0], vec[0][:, 1])


def test_make_vec_entry_point_and_autoreset(two_room_text, tmp_path):
    path = tmp_path / "two.toml"
    path.write_text(two_room_text)
    envs = gym.make_vec(
        ENV_ID, 2, vectorization_mode="vector_entry_point", world=str(path), robot=FAST
    )
    assert isinstance(envs.unwrapped, RoomNavVectorEnv)
    assert envs.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP
    obs, info = envs.reset(seed=0)
    assert info["_start_room"].all()
    done = np.zeros(2, dtype=bool)
    for _ in range(2000):
        obs, r, term, trunc, info = envs.step(wander(obs))
        if done.any():  # the step after an end: a reset, reward 0
            assert np.array_equal(info["_start_room"], done)
            assert np.all(r[done] == 0) and not (term | trunc)[done].any()
            break
        done = term | trunc
        if done.any():
            assert np.array_equal(info["_is_success"], done)
            assert np.array_equal(info["is_success"][done], term[done])
    else:
        pytest.fail("no episode ended")


def test_bad_options_are_refused(e1):
    env = RoomNavEnv(e1)
    with pytest.raises(ConfigError, match="start"):
        env.reset(options={"start": "nowhere"})
    with pytest.raises(ConfigError, match="goal"):
        env.reset(options={"goal": 4})
    with pytest.raises(ConfigError, match="unknown"):
        env.reset(options={"colour": 1})
    with pytest.raises(ConfigError, match="render_mode"):
        RoomNavEnv(e1, render_mode="ascii")
    env.reset(seed=0)
    with pytest.raises(ConfigError, match="finite"):
        env.step(np.array([np.nan, 0.0]))


def test_policy_adapter(e1):
    from rcnav.gym.policy import RCHCPolicy
    from rcnav.rchc.config import HierarchyConfig
    from rcnav.rchc.controller import Controller
    from rcnav.rchc.model import RCHC
    from rcnav.teacher.recording import record

    h = HierarchyConfig()
    small = dataclasses.replace(
        h,
        loc=dataclasses.replace(h.loc, n_units=100),
        nav=dataclasses.replace(h.nav, n_units=60),
        memory=dataclasses.replace(h.memory, n_units=60),
    )
    model = RCHC.create(e1, small)
    data = record(e1, 4000, n_robots=4, seed=2)
    model.fit_localization([data])
    model.fit_navigation([data])
    envs = RoomNavVectorEnv(2, world=e1, start="warmup")
    policy = RCHCPolicy(model, 2)
    obs, info = envs.reset(seed=9)
    # env 1 by hand: a controller of its own listens to the warm-up, then drives, its clock
    # in phase with the policy's (which starts at 0)
    ref = Controller(model, 1)
    period = int(np.lcm(model.config.loc.d_t, model.config.nav.d_t))
    ref.t = -len(info["warmup_obs"][1]) % period
    goals = e1.goal_rooms
    for row in info["warmup_obs"][1]:
        ref.act(row[None, :8], goals[np.argmax(row[8:11])][None])
    for _ in range(30):
        a = policy.act(obs, info)
        assert a.shape == (2, 2) and a.dtype == np.float32 and np.all(np.abs(a) <= 1)
        want = ref.act(obs[1:2, :8], goals[np.argmax(obs[1:2, 8:11], axis=1)])
        np.testing.assert_allclose(a[1], np.clip(want[0] / 300.0, -1, 1), rtol=1e-5, atol=1e-6)
        obs, _, _, _, info = envs.step(a)


def test_missing_gymnasium_gives_the_install_hint(monkeypatch):
    import importlib
    import sys

    real_import = builtins.__import__

    def no_gymnasium(name, *args, **kwargs):
        if name == "gymnasium" or name.startswith("gymnasium."):
            raise ImportError("No module named 'gymnasium'")
        return real_import(name, *args, **kwargs)

    real_import_module = importlib.import_module

    def no_gymnasium_module(name, package=None):
        if name == "gymnasium" or name.startswith("gymnasium."):
            raise ImportError("No module named 'gymnasium'")
        return real_import_module(name, package)

    monkeypatch.setattr(builtins, "__import__", no_gymnasium)
    monkeypatch.setattr(importlib, "import_module", no_gymnasium_module)
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None)
    gone = ("gymnasium", "gymnasium.", "rcnav.gym.")
    for mod in [m for m in sys.modules if m.startswith(gone)]:
        monkeypatch.delitem(sys.modules, mod)
    import rcnav.gym

    assert rcnav.gym.register() is False  # registering imports nothing when it is missing
    assert "gymnasium" not in sys.modules

    with pytest.raises(GymnasiumMissing) as err:
        rcnav.gym.RoomNavEnv  # noqa: B018
    assert str(err.value) == INSTALL_HINT and "\n" not in str(err.value)
    assert 'pip install "rcnav[gym]"' in str(err.value)
    # the task core and the policy need no gymnasium
    from rcnav.gym.core import NavCore

    core = NavCore(load_world("e1"), 2)
    core.reset_env(0)
    core.reset_env(1)
    reward, term, trunc = core.step(np.zeros((2, 2)))
    assert reward.shape == (2,)
