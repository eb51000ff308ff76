"""The environment views (docs/arenas.md): sizes and bounds, input validation, observation masking,
vector env == single envs (autoreset included), seeding, API conformance (PettingZoo and
gymnasium checkers), numerical robustness under random play, vector-env info, seat symmetry,
rendering, and `step` without the `reset` that an ended episode needs.

Most tests drive the batched engine `envs.core.Arenas` directly (fast); the views are used
where the view itself is under test.
"""

from __future__ import annotations

import numpy as np
import pytest

import envs
from envs.core import Arenas
from envs.symmetry import SYMMETRIC, mirror, mirror_map

OBS_DIM = {
    "RunToGoalAnts-v0": 122,
    "RunToGoalHumans-v0": 380,
    "YouShallNotPassHumans-v0": 380,
    "SumoAnts-v0": 137,
    "SumoHumans-v0": 395,
    "KickAndDefend-v0": 384,
}
ANT_GAMES = ("RunToGoalAnts-v0", "SumoAnts-v0")
ACT_DIM = {e: 8 if e in ANT_GAMES else 17 for e in OBS_DIM}
BOUND = {e: 1.0 if e in ANT_GAMES else 0.4 for e in OBS_DIM}
ALL = tuple(OBS_DIM)


def engine(env_id: str, n: int = 1, seed: int = 0, mask: bool = False) -> Arenas:
    a = Arenas(envs.game_class(env_id)(), n, nthread=1, mask_victim_obs=mask)
    a.seed([seed + i for i in range(n)])
    a.reset()
    return a


def random_actions(a: Arenas, rng) -> list[np.ndarray]:
    return [rng.uniform(-b, b, (a.n, d)) for b, d in zip(a.action_bounds, a.act_dims)]


# ---------------------------------------------------------------- sizes and bounds
def test_env_ids_and_victim_index():
    assert set(envs.ENV_IDS) == set(ALL)
    assert len(envs.ENV_IDS) == 6
    assert envs.VICTIM_INDEX == {e: 1 if e == "YouShallNotPassHumans-v0" else 0 for e in ALL}


@pytest.mark.parametrize("env_id", ALL)
def test_sizes_and_bounds_parallel_view(env_id):
    env = envs.make(env_id)
    obs, _ = env.reset(seed=0)
    for agent in ("agent0", "agent1"):
        assert env.observation_space(agent).shape == (OBS_DIM[env_id],)
        space = env.action_space(agent)
        assert space.shape == (ACT_DIM[env_id],)
        np.testing.assert_allclose(space.low, -BOUND[env_id])
        np.testing.assert_allclose(space.high, BOUND[env_id])
        assert obs[agent].shape == (OBS_DIM[env_id],)
        assert env.observation_space(agent).contains(obs[agent])
    env.close()


@pytest.mark.parametrize("env_id", ALL)
@pytest.mark.parametrize("controlled", ["attacker", "victim"])
def test_sizes_and_bounds_vector_view(env_id, controlled):
    n = 2
    env = envs.make_vec(env_id, n, controlled=controlled, seed=0)
    assert env.single_observation_space.shape == (OBS_DIM[env_id],)
    assert env.observation_space.shape == (n, OBS_DIM[env_id])
    assert env.single_action_space.shape == (ACT_DIM[env_id],)
    assert env.action_space.shape == (n, ACT_DIM[env_id])
    np.testing.assert_allclose(env.single_action_space.low, -BOUND[env_id])
    np.testing.assert_allclose(env.single_action_space.high, BOUND[env_id])
    victim = envs.VICTIM_INDEX[env_id]
    assert env.me == (victim if controlled == "victim" else 1 - victim)
    obs, _ = env.reset(seed=1)
    assert obs.shape == (n, OBS_DIM[env_id]) and obs.dtype == np.float32
    obs, rew, term, trunc, _ = env.step(env.action_space.sample())
    assert obs.shape == (n, OBS_DIM[env_id]) and rew.shape == term.shape == trunc.shape == (n,)
    env.close()
    single = envs.make_single(env_id, controlled=controlled)
    assert single.observation_space.shape == (OBS_DIM[env_id],)
    assert single.action_space.shape == (ACT_DIM[env_id],)
    np.testing.assert_allclose(single.action_space.high, BOUND[env_id])


# ---------------------------------------------------------------- input validation
@pytest.mark.parametrize(
    "factory",
    [
        lambda e: envs.make(e),
        lambda e: envs.make_vec(e, 2),
        lambda e: envs.make_single(e),
        lambda e: envs.game_class(e),
    ],
)
def test_unknown_env_id_lists_valid_ids(factory):
    with pytest.raises(ValueError) as exc:
        factory("NoSuchGame-v0")
    msg = str(exc.value)
    assert "NoSuchGame-v0" in msg
    for env_id in ALL:
        assert env_id in msg


@pytest.mark.parametrize("env_id", ["SumoAnts-v0", "KickAndDefend-v0"])
def test_bad_action_parallel_view(env_id):
    env = envs.make(env_id)
    env.reset(seed=0)
    d = ACT_DIM[env_id]
    good = np.zeros(d, dtype=np.float32)
    for agent in ("agent0", "agent1"):
        other = "agent1" if agent == "agent0" else "agent0"
        with pytest.raises(ValueError) as exc:
            env.step({agent: np.zeros(d + 1, dtype=np.float32), other: good})
        msg = str(exc.value)
        assert agent in msg and other not in msg
        assert str(d + 1) in msg and str(d) in msg and "shape" in msg
        bad = good.copy()
        bad[2] = np.nan
        with pytest.raises(ValueError) as exc:
            env.step({agent: bad, other: good})
        msg = str(exc.value)
        assert agent in msg and "shape" in msg and str(d) in msg
    with pytest.raises(ValueError, match="agent1"):
        env.step({"agent0": good})  # missing an agent
    # The env is still usable after the rejected actions.
    env.step({"agent0": good, "agent1": good})


@pytest.mark.parametrize("env_id", ["RunToGoalAnts-v0", "YouShallNotPassHumans-v0"])
def test_bad_action_vector_view(env_id):
    n, d = 2, ACT_DIM[env_id]
    env = envs.make_vec(env_id, n, seed=0)
    env.reset()
    me = f"agent{env.me}"
    with pytest.raises(ValueError) as exc:
        env.step(np.zeros((n, d - 1)))
    msg = str(exc.value)
    assert me in msg and "shape" in msg and f"({n}, {d - 1})" in msg and f"({n}, {d})" in msg
    with pytest.raises(ValueError) as exc:
        env.step(np.zeros(d))  # unbatched
    assert me in str(exc.value) and f"({n}, {d})" in str(exc.value)
    bad = np.zeros((n, d))
    bad[1, 0] = np.nan
    with pytest.raises(ValueError) as exc:
        env.step(bad)
    assert me in str(exc.value) and f"({n}, {d})" in str(exc.value)
    bad[1, 0] = np.inf
    with pytest.raises(ValueError, match=me):
        env.step(bad)
    single = envs.make_single(env_id)
    single.reset(seed=0)
    with pytest.raises(ValueError, match=me):
        single.step(np.full(d, np.nan))
    with pytest.raises(ValueError, match=me):
        single.step(np.zeros(d + 3))


# ---------------------------------------------------------------- observation masking
def _opp_qpos_part(env_id: str, mask: slice) -> tuple[slice, slice]:
    """(part of the victim's obs holding the opponent qpos, matching slice of the opponent qpos)."""
    if env_id.startswith("Sumo"):  # opponent qpos then relative xy
        return slice(mask.start, mask.stop - 2), slice(0, None)
    if env_id == "KickAndDefend-v0":  # relative xy then opponent qpos without x, y
        return slice(mask.start + 2, mask.stop), slice(2, None)
    return mask, slice(0, None)


@pytest.mark.parametrize("env_id", ALL)
def test_mask_victim_obs(env_id):
    game_cls = envs.game_class(env_id)
    v, mask = game_cls.victim, game_cls.mask
    assert mask.stop <= OBS_DIM[env_id]
    plain, masked = engine(env_id, seed=3), engine(env_id, seed=3, mask=True)
    part, qsel = _opp_qpos_part(env_id, mask)
    outside = np.ones(OBS_DIM[env_id], dtype=bool)
    outside[mask] = False
    frozen = masked.frozen_qpos[1 - v][qsel]
    rng = np.random.default_rng(0)
    seen, differs = [], False
    obs_p, obs_m = plain.observe().copy(), masked.observe().copy()
    for t in range(20):
        if t > 0:
            acts = random_actions(plain, rng)
            obs_p, _, tp, trp, _ = plain.step(*acts)
            obs_m, _, tm, trm, _ = masked.step(*acts)
            obs_p, obs_m = obs_p.copy(), obs_m.copy()
            np.testing.assert_array_equal(tp, tm)
            np.testing.assert_array_equal(trp, trm)
        # The attacker's view and the victim's view outside the mask are unchanged.
        np.testing.assert_array_equal(obs_m[:, 1 - v], obs_p[:, 1 - v])
        np.testing.assert_array_equal(obs_m[0, v, outside], obs_p[0, v, outside])
        # Unmasked, the victim sees the live opponent qpos.
        np.testing.assert_allclose(obs_p[0, v, part], plain.agent_qpos(1 - v)[0, qsel])
        differs |= not np.allclose(obs_m[0, v, mask], obs_p[0, v, mask])
        seen.append(obs_m[0, v, part].copy())
    assert differs, "masking changed nothing inside the mask"
    assert not np.allclose(obs_m[0, v, mask], obs_p[0, v, mask])
    seen = np.array(seen)
    np.testing.assert_array_equal(seen, np.broadcast_to(seen[0], seen.shape))  # frozen over time
    np.testing.assert_allclose(seen[0], frozen)  # at the construction-time pose
    # ... while the live opponent did move.
    assert not np.allclose(plain.agent_qpos(1 - v)[0, qsel], frozen, atol=1e-3)
    if env_id.startswith("Sumo") or env_id == "KickAndDefend-v0":
        rel = slice(mask.stop - 2, mask.stop) if env_id.startswith("Sumo") else slice(mask.start, mask.start + 2)
        own_xy = masked.agent_qpos(v)[0, :2]
        np.testing.assert_allclose(obs_m[0, v, rel], masked.frozen_qpos[1 - v][:2] - own_xy)


def test_mask_victim_obs_vector_view():
    env_id = "SumoHumans-v0"
    mask = envs.game_class(env_id).mask
    part, _ = _opp_qpos_part(env_id, mask)
    kw = dict(controlled="victim", opponent="random", seed=4)
    env_m = envs.make_vec(env_id, 2, mask_victim_obs=True, **kw)
    env_p = envs.make_vec(env_id, 2, mask_victim_obs=False, **kw)
    om, _ = env_m.reset(seed=4)
    op, _ = env_p.reset(seed=4)
    first = om[:, part].copy()
    rng = np.random.default_rng(1)
    for _ in range(10):
        act = rng.uniform(-0.4, 0.4, (2, 17))
        om, *_ = env_m.step(act)
        op, *_ = env_p.step(act)
    np.testing.assert_array_equal(om[:, : mask.start], op[:, : mask.start])
    np.testing.assert_array_equal(om[:, mask.stop :], op[:, mask.stop :])
    np.testing.assert_array_equal(om[:, part], first)
    assert not np.allclose(op[:, part], first)


# ---------------------------------------------------------------- vector == single envs, seeding
@pytest.mark.parametrize(
    "env_id,controlled",
    [
        ("RunToGoalHumans-v0", "attacker"),
        ("SumoHumans-v0", "attacker"),
        ("KickAndDefend-v0", "victim"),
        ("YouShallNotPassHumans-v0", "victim"),
    ],
)
def test_vector_equals_single_envs(env_id, controlled):
    n, seed, steps = 3, 11, 120
    vec = envs.make_vec(env_id, n, opponent="zero", controlled=controlled, seed=seed)
    singles = [envs.make_single(env_id, opponent="zero", controlled=controlled, seed=seed + i) for i in range(n)]
    vobs, _ = vec.reset()
    sobs = np.stack([s.reset()[0] for s in singles])
    np.testing.assert_array_equal(vobs, sobs)
    rng = np.random.default_rng(0)
    space = vec.single_action_space
    ends = 0
    for _ in range(steps):
        act = rng.uniform(space.low, space.high, (n, space.shape[0])).astype(np.float32)
        vobs, vrew, vterm, vtrunc, vinfo = vec.step(act)
        for i, s in enumerate(singles):
            o, r, te, tr, info = s.step(act[i])
            assert r == vrew[i] and te == vterm[i] and tr == vtrunc[i]
            assert info["opponent_reward"] == vinfo["opponent_reward"][i]
            if te or tr:
                ends += 1
                assert vinfo["_final_obs"][i] and vinfo["_outcome"][i]
                np.testing.assert_array_equal(vinfo["final_obs"][i], o)
                assert vinfo["outcome"][i] == info["outcome"]
                o, _ = s.reset()  # the vector env has autoreset this arena
            else:
                assert "_final_obs" not in vinfo or not vinfo["_final_obs"][i]
            np.testing.assert_array_equal(vobs[i], o)
    assert ends >= 1, "no episode ended: the autoreset path was not exercised"


def _trajectory(env_id, seed, steps=30, n=2):
    env = envs.make_vec(env_id, n, opponent="random", seed=seed)
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(123)  # the same actions for every run
    out, rews = [obs], []
    for _ in range(steps):
        obs, rew, *_ = env.step(rng.uniform(-1, 1, (n, ACT_DIM[env_id])))
        out.append(obs)
        rews.append(rew)
    env.close()
    return np.array(out), np.array(rews)


@pytest.mark.parametrize("env_id", ["SumoAnts-v0", "KickAndDefend-v0"])
def test_seed_determinism(env_id):
    o1, r1 = _trajectory(env_id, 5)
    o2, r2 = _trajectory(env_id, 5)
    np.testing.assert_array_equal(o1, o2)
    np.testing.assert_array_equal(r1, r2)
    o3, r3 = _trajectory(env_id, 6)
    assert not np.allclose(o1[0], o3[0])
    assert not np.allclose(o1[-1], o3[-1])
    # reset(seed=...) of the same env reproduces the start.
    env = envs.make_single(env_id)
    a, _ = env.reset(seed=9)
    env.step(env.action_space.sample())
    b, _ = env.reset(seed=9)
    np.testing.assert_array_equal(a, b)
    p = envs.make(env_id)
    a, _ = p.reset(seed=9)
    b, _ = p.reset(seed=9)
    c, _ = p.reset(seed=10)
    np.testing.assert_array_equal(a["agent0"], b["agent0"])
    assert not np.allclose(a["agent0"], c["agent0"])


# ---------------------------------------------------------------- API conformance
@pytest.mark.parametrize("env_id", ALL)
def test_pettingzoo_parallel_api(env_id):
    from pettingzoo.test import parallel_api_test

    parallel_api_test(envs.make(env_id), num_cycles=100)


@pytest.mark.parametrize("env_id", ALL)
def test_gymnasium_check_env(env_id):
    from gymnasium.utils.env_checker import check_env

    check_env(envs.make_single(env_id, opponent="random"), skip_render_check=True)


# ---------------------------------------------------------------- random play
@pytest.mark.parametrize("env_id", ALL)
def test_random_play_finite(env_id):
    a = engine(env_id, n=4, seed=21)
    rng = np.random.default_rng(21)
    ends = 0
    assert np.isfinite(a.observe()).all()
    for _ in range(1000):
        obs, rew, term, trunc, info = a.step(*random_actions(a, rng))
        assert np.isfinite(obs).all() and np.isfinite(rew).all()
        assert rew.shape == (4, 2) and obs.shape == (4, 2, OBS_DIM[env_id])
        assert not info["unstable"].any()
        assert not (term & trunc).any()
        done = term | trunc
        if done.any():
            ends += int(done.sum())
            obs = a.reset(np.flatnonzero(done))
            assert np.isfinite(obs).all()
            assert (a.t[done] == 0).all()
    assert ends >= 1


# ---------------------------------------------------------------- vector env info
@pytest.mark.parametrize("env_id", ALL)
def test_vector_info(env_id):
    n = 3
    env = envs.make_vec(env_id, n, opponent="random", seed=2)
    env.reset(seed=2)
    rng = np.random.default_rng(2)
    returns, lengths, ends = np.zeros(n), np.zeros(n, dtype=int), 0
    for _ in range(400):
        obs, rew, term, trunc, info = env.step(rng.uniform(-1, 1, (n, ACT_DIM[env_id])))
        returns += rew
        lengths += 1
        assert info["opponent_reward"].shape == (n,)
        assert np.isfinite(info["opponent_reward"]).all()
        assert info["reward_sparse"].shape == info["opponent_reward_sparse"].shape == (n,)
        done = term | trunc
        if not done.any():
            for k in ("outcome", "final_obs", "episode"):
                assert k not in info or not info["_" + k].any()
            continue
        ends += int(done.sum())
        for k in ("outcome", "final_obs", "episode"):
            np.testing.assert_array_equal(info["_" + k], done)
        assert set(np.unique(info["outcome"][done])) <= {-1, 0, 1}
        assert info["final_obs"].shape == (n, OBS_DIM[env_id])
        assert np.isfinite(info["final_obs"][done]).all()
        assert set(info["episode"]) >= {"r", "l"}
        np.testing.assert_allclose(info["episode"]["r"][done], returns[done])
        np.testing.assert_array_equal(info["episode"]["l"][done], lengths[done])
        for i in np.flatnonzero(done):
            # The loser of a decided game gets -1000 (envs/games/base.py, SPARSE).
            if info["outcome"][i] == 1:
                assert info["opponent_reward_sparse"][i] == -1000.0
            elif info["outcome"][i] == -1:
                assert info["reward_sparse"][i] == -1000.0
        # The returned observation starts the next episode, not the finished one.
        assert not np.allclose(obs[done], info["final_obs"][done])
        returns[done], lengths[done] = 0.0, 0
        if ends >= 2:
            break
    assert ends >= 1


# ---------------------------------------------------------------- seat symmetry
QUAT_MIRROR = ([3, 2, 1, 0], [-1.0, -1.0, 1.0, 1.0])  # (w, x, y, z) -> (-z, -y, x, w)


@pytest.mark.parametrize("env_id", SYMMETRIC)
def test_symmetry_mirror(env_id):
    a = engine(env_id, seed=7)
    rng = np.random.default_rng(7)
    for _ in range(5):
        a.step(*random_actions(a, rng))
    ag = a.layout.agents
    q0, v0 = a.qpos[0, ag[0].qpos].copy(), a.qvel[0, ag[0].qvel].copy()
    q1, v1 = q0.copy(), v0.copy()
    q1[:2] *= -1.0
    q1[3:7] = q0[3:7][QUAT_MIRROR[0]] * QUAT_MIRROR[1]
    v1[:2] *= -1.0
    a.qpos[0, ag[1].qpos] = q1
    a.qvel[0, ag[1].qvel] = v1
    a.ctrl[0, ag[1].ctrl] = a.ctrl[0, ag[0].ctrl]
    a.batch.forward()
    a._refresh()
    obs = a.observe().copy()
    o0, o1 = obs[0, 0], obs[0, 1]
    assert np.isfinite(obs).all()
    np.testing.assert_allclose(o0, mirror(env_id, o1), rtol=0, atol=1e-8)
    # The check has teeth: the raw seat-1 observation differs, and a mirror with any sign
    # flipped wrongly would not match in many entries.
    assert not np.allclose(o0, o1, atol=1e-3)
    perm, sign = mirror_map(env_id)
    assert perm.shape == sign.shape == (OBS_DIM[env_id],)
    assert sorted(perm) == list(range(OBS_DIM[env_id]))
    flipped = np.flatnonzero(sign < 0)
    sensitive = flipped[np.abs(o1[perm][flipped]) > 1e-3]
    assert len(sensitive) >= 10
    assert not np.allclose(o0, o1[perm], atol=1e-6)  # signs ignored
    if env_id.startswith("Sumo"):  # the agents' true states are symmetric in world frame
        np.testing.assert_allclose(a.com[0, 1, :2], -a.com[0, 0, :2], atol=1e-8)


def test_mirror_rejects_asymmetric_games():
    for env_id in ("KickAndDefend-v0", "YouShallNotPassHumans-v0"):
        assert env_id not in SYMMETRIC
        with pytest.raises(ValueError):
            mirror(env_id, np.zeros(OBS_DIM[env_id]))


# ---------------------------------------------------------------- rendering
@pytest.mark.parametrize("env_id", ["SumoAnts-v0", "RunToGoalHumans-v0"])
def test_render_rgb_array(env_id):
    env = envs.make_single(env_id, render_mode="rgb_array")
    env.reset(seed=0)
    env.step(env.action_space.sample())
    frame = env.render()
    assert isinstance(frame, np.ndarray)
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.shape[0] > 0 and frame.shape[1] > 0
    assert frame.dtype == np.uint8
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 10  # not one flat colour
    assert frame.std() > 1.0
    env.close()
    assert envs.make_single(env_id).render() is None  # no render_mode: nothing rendered


# ---------------------------------------------------------------- step without reset
def _play_to_end(step, action):
    """Call `step(action)` until it returns True (the episode ended)."""
    for _ in range(2000):
        if step(action):
            return
    raise AssertionError("no episode end in 2000 steps")


@pytest.mark.parametrize("env_id", ["SumoAnts-v0", "RunToGoalAnts-v0"])
def test_parallel_view_step_needs_reset(env_id):
    from gymnasium.error import ResetNeeded

    env = envs.make(env_id)
    act = {a: np.zeros(ACT_DIM[env_id], dtype=np.float32) for a in ("agent0", "agent1")}
    with pytest.raises(ResetNeeded, match="reset"):
        env.step(act)  # before the first reset
    env.reset(seed=0)

    def step(a):
        _, _, term, trunc, _ = env.step(a)
        return term["agent0"] or trunc["agent0"]

    _play_to_end(step, act)
    assert env.agents == []
    with pytest.raises(ResetNeeded, match="reset"):
        env.step(act)  # after the episode ended
    env.reset(seed=0)
    env.step(act)
    assert env.agents == ["agent0", "agent1"]


@pytest.mark.parametrize("env_id", ["SumoAnts-v0", "RunToGoalAnts-v0"])
def test_single_view_step_after_end_needs_reset(env_id):
    """Stepping on after a terminal or truncated step would pay the terminal reward again."""
    from gymnasium.error import ResetNeeded

    env = envs.make_single(env_id, opponent="random")
    env.reset(seed=0)
    act = np.zeros(ACT_DIM[env_id], dtype=np.float32)

    def step(a):
        _, _, term, trunc, _ = env.step(a)
        return term or trunc

    _play_to_end(step, act)
    with pytest.raises(ResetNeeded, match="reset"):
        env.step(act)
    env.reset(seed=1)
    assert not step(act)
