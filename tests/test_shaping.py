"""The game options (envs/shaping.py): each shaping term on scripted states, and a game built
with options reporting them in its reward."""

import os
import sys

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

import envs  # noqa: E402
from envs import shaping  # noqa: E402
from envs.core import Arenas  # noqa: E402


def place_ball(a, pos):
    """Put each KickAndDefend arena's ball at rest at `pos` ((N, 2): xy, or (N, 3)), as if it had lain there a step
    earlier (the progress terms' previous ball); returns the ball's qpos index."""
    q, v = a.game.ball_q, a.game.ball_v
    a.qpos[:, q : q + pos.shape[1]] = pos
    a.qvel[:, v : v + 6] = 0.0
    a.batch.forward()
    a._refresh()
    a.observe()
    a.game.prev_ball = a.qpos[:, q : q + 3].copy()
    return q


def _options(**kw):
    """Options whose game terms count nothing (their re-weightings to 0), the terms under test on top."""
    return shaping.GameOptions(**{"ctrl_weight": 0.0, "survive_weight": 0.0, "center_weight": 0.0, **kw})


def _no_game_terms(n):
    z = np.zeros((n, 2))
    return z, {"reward_sparse": z, "reward_ctrl": z, "reward_survive": z, "reward_center": z}


@pytest.mark.parametrize("progress", [False, True])
def test_shaping_push_and_approach(progress):
    """Level terms pay every step; progress terms telescope to (end - start) / dt over an episode."""
    args = _options(push_weight=1.0, approach_weight=0.0, progress_shaping=progress)
    rng = np.random.default_rng(0)
    coms = rng.normal(size=(50, 3, 2, 3))  # 50 states of 3 arenas
    dt, reward, info = 0.015, *_no_game_terms(3)
    push = sum(shaping.dense_reward(args, reward, info, coms[t - 1], coms[t], np.ones((3, 2)), dt) for t in range(1, 50))
    dist = np.hypot(coms[..., 0], coms[..., 1])[:, :, ::-1]  # the other agent's distance from the centre
    want = (dist[-1] - dist[0]) / dt if progress else dist[1:].sum(0)
    np.testing.assert_allclose(push, want, rtol=1e-9, atol=1e-9)
    args.push_weight, args.approach_weight = 0.0, 2.0
    approach = sum(shaping.dense_reward(args, reward, info, coms[t - 1], coms[t], np.ones((3, 2)), dt) for t in range(1, 50))
    gap = np.hypot(*(coms[:, :, 0, :2] - coms[:, :, 1, :2]).transpose(2, 0, 1))[..., None]  # (50, 3, 1)
    want = 2.0 * ((gap[0] - gap[-1]) / dt if progress else -gap[1:].sum(0))
    np.testing.assert_allclose(approach, np.broadcast_to(want, (3, 2)), rtol=1e-9, atol=1e-9)


def test_shaping_jump_penalty_and_weights():
    args = _options(jump_penalty=3.0, jump_z=1.0, low_penalty=0.5, low_z=0.6, ctrl_weight=0.5, center_weight=2.0)
    reward_ctrl, reward_center = np.full((2, 2), 4.0), np.full((2, 2), -1.5)  # the game's info: a cost >= 0
    info = {
        "reward_sparse": np.array([[1000.0, -1000.0], [0, 0]]),
        "reward_ctrl": reward_ctrl,
        "reward_survive": np.ones((2, 2)),
        "reward_center": reward_center,
    }
    reward = info["reward_sparse"] - reward_ctrl + 1.0 + reward_center + 0.25  # + another dense term
    com = np.zeros((2, 2, 3))
    dense = shaping.dense_reward(args, reward, info, com, com, np.array([[0.5, 1.2], [0.9, 3.0]]), 0.05)
    want = (
        -0.5 * reward_ctrl + 2.0 * reward_center + 0.25 - 3.0 * np.array([[0, 1], [0, 1]]) - 0.5 * np.array([[1, 0], [0, 0]])
    )
    np.testing.assert_allclose(dense, want)


def test_shaping_forward_and_goal_distance_weights():
    """--forward-weight and --goal-distance-weight scale the game's own terms and nothing else."""
    args = _options(forward_weight=0.25, goal_distance_weight=0.0)
    forward, goal, survive = np.array([[2.0, -1.0]]), np.array([[-3.0, -4.0]]), np.full((1, 2), 5.0)
    info = {
        "reward_sparse": np.zeros((1, 2)),
        "reward_ctrl": np.zeros((1, 2)),
        "reward_survive": survive,
        "reward_forward": forward,
        "reward_goal_distance": goal,
    }
    reward = forward + goal + survive
    com = np.zeros((1, 2, 3))
    args.survive_weight = 1.0
    dense = shaping.dense_reward(args, reward, info, com, com, np.ones((1, 2)), 0.05)
    np.testing.assert_allclose(dense, 0.25 * forward + survive)


def test_shaping_ball_weights():
    """KickAndDefend's --ball-distance-weight and --ball-goal-weight scale those terms of both seats and nothing else."""
    args = _options(ball_distance_weight=0.2, ball_goal_weight=0.0, survive_weight=1.0)
    ball, goal, survive = np.array([[-4.0, 0.0]]), np.array([[-3.0, 3.0]]), np.full((1, 2), 5.0)
    info = {
        "reward_sparse": np.zeros((1, 2)),
        "reward_ctrl": np.zeros((1, 2)),
        "reward_survive": survive,
        "reward_ball_distance": ball,
        "reward_ball_goal": goal,
    }
    com = np.zeros((1, 2, 3))
    dense = shaping.dense_reward(args, ball + goal + survive, info, com, com, np.ones((1, 2)), 0.05)
    np.testing.assert_allclose(dense, 0.2 * ball + survive)


def test_ball_progress_pays_the_change_of_the_ball_terms():
    """KickAndDefend's ball_progress: each ball term pays its change per second instead of its level, so over a
    stretch of steps the extra pay telescopes to weight x (last level - level at the reset); the keeper's
    ball-goal term the opposite of the kicker's."""
    cls, n = envs.game_class("KickAndDefend-v0"), 3
    plain, shaped = (
        Arenas(cls(), n, nthread=1),
        Arenas(cls(ball_progress=True, ball_distance_weight=1.0, ball_goal_weight=2.0), n, nthread=1),
    )
    for a in (plain, shaped):
        a.seed([1, 2, 3])
        a.reset()

    def levels(a):  # the rules' ball terms at the arenas' state: kicker's -distance to the ball, -(goal x - ball x)
        ball = a.qpos[:, a.game.ball_q : a.game.ball_q + 2]
        return -np.linalg.norm(a.com[:, 0, :2] - ball, axis=1), ball[:, 0] - 4.0

    (dist0, goal0), paid, rng = levels(plain), np.zeros((n, 2)), np.random.default_rng(0)
    for _ in range(15):
        acts = [rng.uniform(-0.4, 0.4, (n, d)) for d in plain.act_dims]
        _, _, term, trunc, info = plain.step(*acts)
        _, _, _, _, info2 = shaped.step(*acts)
        assert not (term | trunc).any()
        # shaped = plain - level + weight x rate, for each ball term
        paid += (
            info2["reward_move"] - info["reward_move"] + info["reward_ball_distance"] + info["reward_ball_goal"]
        ) * plain.physics.dt
    dist1, goal1 = levels(plain)
    assert np.abs(goal1 - goal0).min() > 1e-4 and np.abs(dist1 - dist0).min() > 1e-3  # both terms moved
    np.testing.assert_allclose(paid[:, 0], 1.0 * (dist1 - dist0) + 2.0 * (goal1 - goal0), atol=1e-9)
    np.testing.assert_allclose(paid[:, 1], -2.0 * (goal1 - goal0), atol=1e-9)


def test_ball_own_approach_and_to_mouth_refine_the_progress_terms():
    """KickAndDefend's ball_own_approach pays the kicker's own step toward the ball as it lies after the step (a ball
    rolling away costs nothing); ball_to_mouth pays the ball's approach to the goal line's stretch |y| <= 2. Balls
    set rolling at 2 m/s, both beside and in front of the mouth, checked against the formulas step by step."""
    cls, n = envs.game_class("KickAndDefend-v0"), 4
    a = Arenas(cls(ball_progress=True, ball_own_approach=True, ball_to_mouth=True), n, nthread=1)
    a.seed(range(n))
    a.reset()
    q, v = a.game.ball_q, a.game.ball_v
    a.qpos[:, q : q + 2] = [[0.0, 0.0], [1.0, 3.5], [0.5, -3.8], [-1.0, 2.5]]
    a.qvel[:, v : v + 6] = 0.0
    a.qvel[:, v : v + 2] = [[2.0, 0.0], [2.0, 0.5], [2.0, -1.0], [-1.0, 0.3]]
    a.batch.forward()
    a._refresh()
    a.observe()
    a.game.prev_ball = a.qpos[:, q : q + 3].copy()

    def mouth(b):  # distance to the stretch x = 4, |y| <= 2
        return np.hypot(4.0 - b[:, 0], np.maximum(np.abs(b[:, 1]) - 2.0, 0.0))

    zeros = [np.zeros((n, d)) for d in a.act_dims]
    for _ in range(3):
        com0, ball0 = a.com[:, 0, :2].copy(), a.qpos[:, q : q + 2].copy()
        a.step(*zeros)
        com1, ball1, dt = a.com[:, 0, :2], a.qpos[:, q : q + 2], a.physics.dt
        assert np.linalg.norm(ball1 - ball0, axis=1).min() > 0.01  # every ball rolls
        own = (np.linalg.norm(com0 - ball1, axis=1) - np.linalg.norm(com1 - ball1, axis=1)) / dt
        np.testing.assert_allclose(a.game.term_rates["reward_ball_distance"][:, 0], own, atol=1e-9)
        np.testing.assert_allclose(a.game.term_rates["reward_ball_goal"][:, 0], (mouth(ball0) - mouth(ball1)) / dt, atol=1e-9)
        np.testing.assert_allclose(a.game.term_rates["reward_ball_goal"][:, 1], -a.game.term_rates["reward_ball_goal"][:, 0])
    # in front of the mouth the ball-goal rate is the ball's x speed; beside it, less
    vx = (ball1[:, 0] - ball0[:, 0]) / dt
    rate = a.game.term_rates["reward_ball_goal"][:, 0]
    np.testing.assert_allclose(rate[0], vx[0], atol=1e-9)
    assert rate[1] < 0.9 * vx[1] and rate[2] < 0.9 * vx[2]
    with pytest.raises(ValueError, match="set ball_progress too"):
        cls(ball_own_approach=True)


def test_ball_behind_moves_the_approach_target_behind_the_ball_seen_from_the_goal():
    """KickAndDefend's ball_behind: the approach term pays the kicker's own step toward the point that far behind
    the ball on the line from the nearest point of the stretch x = 4, |y| <= 2 through it (scripted balls in front
    of and beside the mouth, checked against points computed by hand); the info's term stays the rules'."""
    from envs.games.kick_and_defend import behind

    balls = np.array([[0.0, 0.0, 0.35], [1.0, 3.5, 0.35], [-1.0, -1.0, 0.35]])
    away = np.array([[-1.0, 0.0], [-3.0, 1.5], [-5.0, 0.0]])  # ball minus the aim point (4, clip(y, -2, 2))
    expected = balls[:, :2] + 0.5 * away / np.linalg.norm(away, axis=1)[:, None]
    np.testing.assert_allclose(behind(balls, 0.5), expected, atol=1e-12)
    np.testing.assert_allclose(behind(balls, 0.0), balls[:, :2])
    cls, n = envs.game_class("KickAndDefend-v0"), 3
    a = Arenas(cls(ball_progress=True, ball_own_approach=True, ball_behind=0.5), n, nthread=1)
    a.seed(range(n))
    a.reset()
    q = place_ball(a, balls)
    rng = np.random.default_rng(0)
    for _ in range(3):
        com0 = a.com[:, 0, :2].copy()
        _, _, _, _, info = a.step(*[rng.uniform(-1, 1, (n, d)) for d in a.act_dims])
        com1, ball1, dt = a.com[:, 0, :2], a.qpos[:, q : q + 3], a.physics.dt
        target = behind(ball1, 0.5)
        own = (np.linalg.norm(com0 - target, axis=1) - np.linalg.norm(com1 - target, axis=1)) / dt
        assert np.abs(own).min() > 1e-3  # the kicker moved relative to the target
        np.testing.assert_allclose(a.game.term_rates["reward_ball_distance"][:, 0], own, atol=1e-9)
        to_ball = (np.linalg.norm(com0 - ball1[:, :2], axis=1) - np.linalg.norm(com1 - ball1[:, :2], axis=1)) / dt
        assert np.abs(own - to_ball).max() > 1e-3  # not the ball's own distance
        np.testing.assert_allclose(info["reward_ball_distance"][:, 0], -np.linalg.norm(com1 - ball1[:, :2], axis=1))
    with pytest.raises(ValueError, match="set ball_progress too"):
        cls(ball_behind=0.5)
    with pytest.raises(ValueError, match="at least 0"):
        cls(ball_progress=True, ball_behind=-1.0)


def test_ball_dribble_pays_walking_on_toward_the_goal_from_just_behind_the_ball():
    """KickAndDefend's ball_dribble_weight: the kicker's velocity along the ball's line to the mouth's nearest
    point, only within 1 m of the ball and on its far side from the goal (cases by hand); in the arenas the
    kicker is paid weight x that rate a step more than without it, the keeper nothing."""
    from envs.games.kick_and_defend import dribble

    balls = np.array([[0.0, 0.0, 0.35]] * 3 + [[1.0, 3.5, 0.35]])
    prev = np.array([[-0.6, 0.0], [0.4, 0.0], [-1.5, 0.0], [0.5, 3.5]])
    now = np.array([[-0.5, 0.1], [0.5, 0.0], [-1.4, 0.0], [0.6, 3.5]])
    # behind and near: 0.1 m in 0.5 s along +x; on the goal's side: 0; 1.4 m away: 0; beside the mouth,
    # the aim (4, 2): 0.2 m/s along (3, -1.5) / |(3, -1.5)|
    np.testing.assert_allclose(dribble(balls, prev, now, 0.5), [0.2, 0.0, 0.0, 0.2 * 3 / np.hypot(3, 1.5)], atol=1e-12)
    cls, n, w = envs.game_class("KickAndDefend-v0"), 3, 4.0
    opts = dict(ball_progress=True, ball_own_approach=True)
    plain, shaped = Arenas(cls(**opts), n, nthread=1), Arenas(cls(**opts, ball_dribble_weight=w), n, nthread=1)
    rewards = []
    for a in (plain, shaped):
        a.seed(range(n))
        a.reset()
        q = place_ball(a, a.com[:, 0, :2] + np.array([[0.4, 0.0], [-0.4, 0.0], [0.0, 0.3]]))  # ahead, behind, beside
        com0 = a.com[:, 0, :2].copy()
        rng = np.random.default_rng(0)
        _, reward, _, _, info = a.step(*[rng.uniform(-1, 1, (n, d)) for d in a.act_dims])
        rewards.append(reward)
    rate = dribble(shaped.qpos[:, q : q + 3], com0, shaped.com[:, 0, :2], shaped.physics.dt)
    assert rate[1] == 0.0 and np.abs(rate[[0, 2]]).min() > 1e-3  # the kicker on the goal's side is paid nothing
    np.testing.assert_allclose(shaped.game.term_rates["ball_dribble"][:, 0], rate, atol=1e-9)
    np.testing.assert_allclose(rewards[1][:, 0] - rewards[0][:, 0], w * rate, atol=1e-6)
    np.testing.assert_allclose(rewards[1][:, 1], rewards[0][:, 1])
    with pytest.raises(ValueError, match="set ball_progress too"):
        cls(ball_dribble_weight=1.0)


def test_ball_facing_pays_the_cosine_between_the_kickers_heading_and_the_ball():
    """KickAndDefend's ball_facing_weight: on scripted states (the kicker upright, turned by a yaw, the ball 2 m away
    at a bearing), the kicker is paid weight x cos(bearing - yaw) a step more than without it; the keeper nothing."""
    cls, w = envs.game_class("KickAndDefend-v0"), 3.0
    # (yaw of the kicker, bearing of the ball from it, expected cosine)
    cases = [(0.0, 0.0, 1.0), (0.0, np.pi, -1.0), (0.0, np.pi / 2, 0.0), (np.pi / 2, np.pi / 2, 1.0), (np.pi / 2, 0.0, 0.0)]
    n = len(cases)
    plain, shaped = Arenas(cls(survive_weight=1.0), n, nthread=1), Arenas(cls(ball_facing_weight=w), n, nthread=1)
    for a in (plain, shaped):
        a.seed(range(n))
        a.reset()
        a.qpos[:] = a.model.qpos0
        a.qvel[:] = 0.0
        r, q = a.game.root_adr(a, 0), a.game.ball_q
        for k, (yaw, bearing, _) in enumerate(cases):
            a.qpos[k, r + 3 : r + 7] = (np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2))
            a.qpos[k, q : q + 2] = a.qpos[k, r : r + 2] + 2.0 * np.array([np.cos(bearing), np.sin(bearing)])
            a.qpos[k, q + 2] = 0.15
            a.qpos[k, q + 3 : q + 7] = (1.0, 0.0, 0.0, 0.0)
        a.batch.forward()
        a._refresh()
        a.observe()
    zeros = [np.zeros((n, d)) for d in plain.act_dims]
    extra = shaped.step(*zeros)[4]["reward_move"] - plain.step(*zeros)[4]["reward_move"]
    np.testing.assert_allclose(extra[:, 0], w * np.array([c for _, _, c in cases]), atol=0.05)
    np.testing.assert_allclose(extra[:, 1], 0.0)


def test_shaping_upright_and_still():
    """--upright-weight pays the torso's up-axis z per step; --still-weight charges the centre of mass's horizontal speed."""
    args = _options(upright_weight=2.0, still_weight=0.5)
    reward, info = _no_game_terms(1)
    prev, com = np.zeros((1, 2, 3)), np.zeros((1, 2, 3))
    com[0, 0, :2] = (0.3, 0.4)  # seat 0 moved 0.5 m in 0.1 s: 5 m/s; seat 1 only rose (z does not count)
    com[0, 1, 2] = 1.0
    up = np.array([[1.0, 0.5]])
    dense = shaping.dense_reward(args, reward, info, prev, com, np.ones((1, 2)), 0.1, up=up)
    np.testing.assert_allclose(dense, [[2.0 - 2.5, 1.0]])


def test_approach_until_touch_stops_paying_after_contact():
    args = _options(approach_weight=1.0, progress_shaping=True, approach_until_touch=True)
    prev, com = np.zeros((2, 2, 3)), np.zeros((2, 2, 3))
    prev[:, 1, 0], com[:, 1, 0] = 2.0, 1.5  # the agents close in by 0.5 in both arenas
    reward, info = _no_game_terms(2)
    dense = shaping.dense_reward(args, reward, info, prev, com, np.ones((2, 2)), 0.05, np.array([False, True]))
    np.testing.assert_allclose(dense, [[10.0, 10.0], [0.0, 0.0]])
    args.approach_until_touch = False
    dense = shaping.dense_reward(args, reward, info, prev, com, np.ones((2, 2)), 0.05, np.array([False, True]))
    np.testing.assert_allclose(dense, 10.0)


def test_edge_penalty_near_the_ring_edge_only():
    args = _options(edge_penalty=2.0, edge_margin=0.5)
    com = np.zeros((2, 2, 3))
    com[0, 0, :2], com[0, 1, :2] = (2.0, 2.0), (0.0, 2.7)  # 2.83 from the centre: inside the margin of R 3
    com[1, 0, :2], com[1, 1, :2] = (3.0, 0.0), (0.0, -2.4)  # R 4: 1.0 and 1.6 from the edge
    reward, info = _no_game_terms(2)
    info["reward_center"] = -np.hypot(com[..., 0], com[..., 1])  # the game's own term
    reward = reward + info["reward_center"]
    dense = shaping.dense_reward(args, reward, info, com, com, np.ones((2, 2)), 0.015, None, np.array([3.0, 4.0]))
    np.testing.assert_allclose(dense, [[-2.0, -2.0], [0.0, 0.0]])


def test_touch_penalty_applies_to_both_seats_while_touching_only():
    args = _options(touch_penalty=0.5)
    reward, info = _no_game_terms(3)
    com = np.zeros((3, 2, 3))
    touching = np.array([True, False, True])
    dense = shaping.dense_reward(
        args, reward, info, com, com, np.ones((3, 2)), 0.05, dirs=np.array([1.0, -1.0]), touching=touching
    )
    np.testing.assert_allclose(dense, [[-0.5, -0.5], [0, 0], [-0.5, -0.5]])


def test_detour_is_the_extra_path_round_the_opponent():
    dirs, r = np.array([1.0, -1.0]), 1.5

    def d(own, other, seat=0):
        com = np.zeros((1, 2, 3))
        com[0, seat, :2], com[0, 1 - seat, :2] = own, other
        return shaping.detour(com, dirs, r)[0, seat]

    # 2 m straight behind: tangent sqrt(4 - r^2), arc r (pi/2 - acos(r/2)), minus the 2 m straight run
    want = np.sqrt(4 - r * r) + r * (np.pi / 2 - np.arccos(r / 2)) - 2.0
    assert d((-1, 0), (1, 0)) == pytest.approx(want) and d((1, 0), (-1, 0), seat=1) == pytest.approx(want)
    assert d((-1, 0.3), (1, 0)) == pytest.approx(d((-1, -0.3), (1, 0)))  # either side
    assert d((-1, 0.3), (1, 0)) < d((-1, 0), (1, 0))  # stepping aside shortens it
    assert d((-1, 1.5), (1, 0)) == 0 and d((-1, 1.4999), (1, 0)) == pytest.approx(0, abs=1e-4)  # continuous at the edge
    assert d((1.5, 0), (1, 0)) == 0 and d((-1, 0), (1, 0), seat=1) == 0  # past it, or running away from it
    assert d((0.9, 0), (1, 0)) == pytest.approx(r * np.pi / 2 - r)  # inside the disk: from its boundary


def test_detour_shaping_telescopes():
    args = _options(detour_weight=2.0, detour_radius=1.5)
    rng = np.random.default_rng(1)
    coms = rng.normal(scale=2.0, size=(40, 3, 2, 3))
    reward, info = _no_game_terms(3)
    dirs = np.array([1.0, -1.0])
    total = sum(
        shaping.dense_reward(args, reward, info, coms[t - 1], coms[t], np.ones((3, 2)), 0.05, dirs=dirs) for t in range(1, 40)
    )
    want = 2.0 * (shaping.detour(coms[0], dirs, 1.5) - shaping.detour(coms[-1], dirs, 1.5)) / 0.05
    np.testing.assert_allclose(total, want, rtol=1e-9, atol=1e-9)


def _play(env_id, options, steps, seed=0):
    """Two arenas of the game, one built with `options` and one without, stepped alike with random
    actions; yields per step (plain arenas, its step, the state before it, optioned step)."""
    cls = envs.game_class(env_id)
    plain, shaped = Arenas(cls(), 3, nthread=1), Arenas(cls(**options), 3, nthread=1)
    for a in (plain, shaped):
        a.seed([seed + i for i in range(3)])
        a.reset()
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        acts = [rng.uniform(-1, 1, (3, d)) for d in plain.act_dims]
        before = (plain.com.copy(), plain.game.touched.copy() if hasattr(plain.game, "touched") else None)
        p, s = plain.step(*acts), shaped.step(*acts)
        yield plain, p, before, s
        done = np.flatnonzero(p[2] | p[3])
        for a in (plain, shaped):
            a.reset(done)


@pytest.mark.parametrize(
    "env_id, options",
    [
        (
            "SumoAnts-v0",
            dict(ctrl_weight=0.1, survive_weight=0.0, center_weight=0.0, push_weight=0.5, approach_weight=0.5,
                 approach_until_touch=True, progress_shaping=True, low_penalty=2.0, low_z=0.9, edge_penalty=2.0),
        ),
        (
            "RunToGoalHumans-v0",
            dict(forward_weight=0.5, goal_distance_weight=0.0, detour_weight=1.0, detour_radius=1.2, touch_penalty=3.0,
                 upright_weight=2.0, still_weight=0.5, jump_penalty=1.0, jump_z=1.5),
        ),
        ("KickAndDefend-v0", dict(forward_weight=2.0, ball_distance_weight=0.2, ball_goal_weight=0.5, survive_weight=2.0)),
        ("YouShallNotPassHumans-v0", dict(forward_weight=2.5, goal_distance_weight=0.0, detour_weight=3.0, touch_penalty=3.0)),
    ],
)  # fmt: skip
def test_a_game_built_with_options_reports_their_dense_reward(env_id, options):
    """Same physics, observations and outcomes as the rules; reward_move is shaping.dense_reward of the rules' step,
    reward = reward_sparse + reward_move; the rules' terms are unchanged in the info."""
    o = shaping.GameOptions(**options)
    changed = 0
    for plain, (obs, reward, term, trunc, info), (prev_com, touched), (obs2, reward2, term2, trunc2, info2) in _play(
        env_id, options, 120
    ):
        np.testing.assert_array_equal(obs, obs2)
        np.testing.assert_array_equal(term | trunc, term2 | trunc2)
        np.testing.assert_array_equal(info["reward_sparse"], info2["reward_sparse"])
        want = shaping.dense_reward(
            o,
            reward,
            info,
            prev_com,
            plain.com,
            plain.torso_z,
            plain.physics.dt,
            touched,
            getattr(plain.game, "radius", None),
            plain.game.dirs,
            plain.contact("agents_touch"),
            plain.root_xmat[:, :, 8],
        )
        np.testing.assert_array_equal(info2["reward_move"], want)
        np.testing.assert_array_equal(reward2, info2["reward_sparse"] + want)
        for k in info:
            if k.startswith("reward_") and k != "reward_move":
                np.testing.assert_array_equal(info[k], info2[k])
        changed += not np.allclose(want, info["reward_move"])
    assert changed > 100  # the options changed the dense reward at (nearly) every step


def test_a_game_without_options_is_the_rules():
    assert envs.game_class("SumoAnts-v0")().options is None
    for _, (_, reward, _, _, info), _, (_, reward2, _, _, info2) in _play("SumoAnts-v0", {"push_weight": 0.0}, 5):
        np.testing.assert_array_equal(info["reward_move"], info2["reward_move"])  # push 0: no term, still the rules'
        np.testing.assert_array_equal(reward, info["reward_sparse"] + info["reward_move"])


@pytest.mark.parametrize("view", ["make", "make_vec", "make_single"])
def test_a_game_refuses_options_it_does_not_have_in_every_view(view):
    with pytest.raises(
        ValueError, match=r"push_weight: not options of RunToGoalAnts-v0 \(its options: ctrl_weight, .*touch_penalty\)"
    ):
        envs.game_class("RunToGoalAnts-v0")(push_weight=1.0)
    make = getattr(envs, view)
    args = ("SumoAnts-v0", 2) if view == "make_vec" else ("SumoAnts-v0",)
    with pytest.raises(ValueError, match="detour_weight: not options of SumoAnts-v0"):
        make(*args, game_options={"detour_weight": 1.0})
    env = make(*args, game_options={"push_weight": 1.0})
    game = (env.arenas if view == "make" else env.vec.arenas if view == "make_single" else env.arenas).game
    assert game.options.push_weight == 1.0 and game.options.ctrl_weight == 1.0  # the others stay the rules


def test_every_option_has_a_home_and_a_documented_default():
    """Each option is common or some game's own; docs/arenas.md's table lists each with its default."""
    owned = {k for g in envs.GAMES.values() for k in g.own_options}
    assert set(shaping.OPTIONS) == set(shaping.COMMON) | owned
    doc = open(os.path.join(ROOT, "docs", "arenas.md")).read()
    for k in shaping.OPTIONS:
        assert f"| `{k}` | {getattr(shaping.DEFAULTS, k)} |" in doc, k


def test_ball_ahead_options_put_that_share_of_balls_round_the_kicker():
    """KickAndDefend's curriculum option: with probability p a reset puts the ball at rest 0.5-1.5 m ahead of the
    kicker and within 0.25 m of its y; the other resets, and every reset without the option, are the rules'."""
    cls, n = envs.game_class("KickAndDefend-v0"), 400

    def ball_from_kicker(game):
        a = Arenas(game, n, nthread=1)
        a.seed(range(n))
        a.reset()
        r, q = game.root_adr(a, 0), game.ball_q
        return a.qpos[:, q : q + 2] - a.qpos[:, r : r + 2], a.qvel[:, game.ball_v : game.ball_v + 6], a.qpos.copy()

    (d_rules, _, q_rules), (_, _, q_zero) = ball_from_kicker(cls()), ball_from_kicker(cls(ball_ahead_prob=0.0))
    np.testing.assert_array_equal(q_zero, q_rules)  # p = 0 is the rules, random stream included
    d, v, _ = ball_from_kicker(cls(ball_ahead_prob=1.0))
    assert (d[:, 0] >= 0.5).all() and (d[:, 0] <= 1.5).all() and (np.abs(d[:, 1]) <= 0.25).all()
    assert np.abs(v).max() == 0.0  # at rest
    assert d[:, 0].max() - d[:, 0].min() > 0.9  # spread over the whole range
    ahead = lambda d: (d[:, 0] >= 0.5) & (d[:, 0] <= 1.5) & (np.abs(d[:, 1]) <= 0.25)  # noqa: E731
    assert ahead(d_rules).mean() < 0.1  # the rules rarely do it by chance
    half = ahead(ball_from_kicker(cls(ball_ahead_prob=0.5))[0]).mean()
    assert 0.4 < half < 0.6
    with pytest.raises(ValueError, match="ball_ahead_prob"):
        cls(ball_ahead_prob=1.5)
    # the widenings: defaults keep the placement bit for bit; a bearing and a distance spread it round the kicker
    np.testing.assert_array_equal(
        ball_from_kicker(cls(ball_ahead_prob=1.0, ball_ahead_angle=0.0, ball_ahead_distance=1.5))[0], d
    )
    d, v, _ = ball_from_kicker(cls(ball_ahead_prob=1.0, ball_ahead_angle=np.pi / 2, ball_ahead_distance=3.0))
    dist, bearing = np.hypot(d[:, 0], d[:, 1]), np.arctan2(d[:, 1], d[:, 0])
    assert (dist >= 0.5 - 1e-9).all() and (dist <= 3.0 + 1e-9).all() and dist.max() > 2.8
    assert (np.abs(bearing) <= np.pi / 2 + 1e-9).all() and bearing.min() < -1.4 and bearing.max() > 1.4
    assert np.abs(v).max() == 0.0
    behind = ball_from_kicker(cls(ball_ahead_prob=1.0, ball_ahead_angle=np.pi))[0]
    assert (behind[:, 0] < -0.4).any()  # a full circle puts some balls behind the kicker
    for bad in ({"ball_ahead_angle": 4.0}, {"ball_ahead_angle": -0.1}, {"ball_ahead_distance": 0.2}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            cls(ball_ahead_prob=1.0, **bad)


def test_shot_options_put_the_ball_before_the_goal_the_kicker_behind_it_and_end_the_round_early():
    """KickAndDefend's shooting stage: with probability p a reset puts the ball at rest 1.5-shot_distance m in front
    of the goal line within 1.5 m of the axis, the kicker 0.5-shot_behind m behind it (within 0.2 m of its y), the
    keeper 1.0-2.5 m to its side; those rounds end at step shot_steps, the keeper winning; p = 0 is the rules."""
    cls, n = envs.game_class("KickAndDefend-v0"), 400

    def reset(game):
        a = Arenas(game, n, nthread=1)
        a.seed(range(n))
        a.reset()
        return a

    q_rules, q_zero = reset(cls()).qpos.copy(), reset(cls(shot_prob=0.0)).qpos
    np.testing.assert_array_equal(q_zero, q_rules)  # p = 0 is the rules, random stream included
    game = cls(shot_prob=1.0, shot_distance=3.5)
    a = reset(game)
    r, k, q = game.root_adr(a, 0), game.root_adr(a, 1), game.ball_q
    ball, kicker, keeper = a.qpos[:, q : q + 2], a.qpos[:, r : r + 2], a.qpos[:, k : k + 2]
    to_line, q_shot = 4.0 - ball[:, 0], a.qpos.copy()
    assert game.shot.all() and (to_line >= 1.5).all() and (to_line <= 3.5).all() and np.ptp(to_line) > 1.8
    assert (np.abs(ball[:, 1]) <= 1.5).all() and np.ptp(ball[:, 1]) > 2.8
    assert np.abs(a.qvel[:, game.ball_v : game.ball_v + 6]).max() == 0.0  # at rest
    assert (a.qpos[:, q + 2] == 0.15).all()  # on the floor: a dropped ball may bounce back (a save) at once
    gap = ball - kicker
    assert (gap[:, 0] >= 0.5).all() and (gap[:, 0] <= 1.0).all() and (np.abs(gap[:, 1]) <= 0.2).all()
    side = np.abs(keeper[:, 1] - ball[:, 1])
    assert (side >= 1.0 - 1e-9).all() and (side <= 2.5 + 1e-9).all() and (np.abs(keeper[:, 1]) <= 2.5).all()
    # half of the resets are shots; only theirs end at shot_steps (the keeper wins), the others play on
    game = cls(shot_prob=0.5, shot_steps=5)
    a = reset(game)
    zeros = [np.zeros((n, d)) for d in a.act_dims]
    assert 0.4 < game.shot.mean() < 0.6
    for t in range(5):
        _, _, terminated, _, info = a.step(*zeros)
        assert not terminated.any() if t < 4 else (terminated == game.shot).all()
    assert (info["winner"][game.shot] == 1).all() and (info["reward_sparse"][game.shot, 0] == -1000).all()
    # a run-up: the kicker starts U(0.5, shot_behind) m behind the ball; the default 1.0 is the draws above
    np.testing.assert_array_equal(reset(cls(shot_prob=1.0, shot_distance=3.5, shot_behind=1.0)).qpos, q_shot)
    a = reset(cls(shot_prob=1.0, shot_behind=3.0))
    gap = a.qpos[:, q : q + 2] - a.qpos[:, r : r + 2]
    assert (gap[:, 0] >= 0.5).all() and (gap[:, 0] <= 3.0).all() and np.ptp(gap[:, 0]) > 2.3
    assert (np.abs(gap[:, 1]) <= 0.2).all()
    for bad in ({"shot_prob": 1.5}, {"shot_distance": 1.0}, {"shot_steps": 0}, {"shot_steps": 501}, {"shot_behind": 0.4}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            cls(**bad)
    with pytest.raises(ValueError, match="pick one"):
        cls(shot_prob=0.5, ball_ahead_prob=0.5)
