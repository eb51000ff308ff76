"""KickAndDefend's target rule (kick_and_defend.target_point): the point a kicker walks to, round
behind the ball and then on through it toward the goal; read by a policy in place of the ball's
offset (the heading spec's "target") and paid by the game option ball_target."""

import numpy as np
import pytest
import torch

import envs
from envs.core import Arenas
from envs.games import kick_and_defend as kd
from envs.policy import NumpyActor, Policy, check_heading, load_policy, save_policy, with_heading_inputs
from tests.test_shaping import place_ball

SPEC = {"behind": 0.3, "lead": 3.0, "lateral": 0.2, "detour": 0.8}


def test_target_point_by_hand():
    """Ball at the origin (aim (4, 0), u = +x, the line's normal +y) and beside the mouth at (1, 3.5)
    (aim (4, 2)): lined up behind it, the point `lead` ahead; behind but off the line, the point
    `behind` behind; level with it or past it, that point moved `detour` to the kicker's side."""
    balls = np.array([[0.0, 0.0, 0.15]] * 4 + [[1.0, 3.5, 0.15]])
    u = np.array([3.0, -1.5]) / np.hypot(3.0, 1.5)
    own = np.array([[-0.5, 0.1], [-0.5, 0.5], [0.2, -0.4], [-0.2, 0.25], [1.0, 3.5] - 1.0 * u])
    expected = np.array([[3.0, 0.0], [-0.3, 0.0], [-0.3, -0.8], [-0.3, 0.8], [1.0, 3.5] + 3.0 * u])
    np.testing.assert_allclose(kd.target_point(balls, own, **SPEC), expected, atol=1e-12)


def kd_obs(steps=30):
    """(arenas, kicker observations) of 6 KickAndDefend arenas after random steps."""
    a = Arenas(envs.game_class("KickAndDefend-v0")(), 6, nthread=1)
    a.seed(range(6))
    obs = a.reset()
    rng = np.random.default_rng(0)
    for _ in range(steps):
        obs = a.step(*(rng.uniform(-0.4, 0.4, (6, d)) for d in a.act_dims))[0]
    return a, obs[:, 0]


def test_with_target_reads_the_rules_point_from_the_observation_alone():
    """with_target replaces obs 378:380 (ball minus own torso xy) by the rule's point minus own xy,
    computed from the observation; every other entry stays; numpy and torch agree."""
    a, obs = kd_obs()
    out = kd.with_target(obs, SPEC)
    own = a.agent_qpos(0)[:, :2]
    np.testing.assert_allclose(out[:, 378:380] + own, kd.target_point(a.game.ball(a)[0], own, **SPEC), atol=1e-9)
    assert np.abs(out[:, 378:380] - obs[:, 378:380]).max() > 0.1  # the rule moved the point
    keep = np.r_[0:378, 380:384]
    np.testing.assert_array_equal(out[:, keep], obs[:, keep])
    np.testing.assert_allclose(kd.with_target(torch.tensor(obs), SPEC).numpy(), out, atol=1e-12)


def test_a_policy_with_a_target_rule_plays_alike_in_numpy_and_round_trips(tmp_path):
    """A policy whose spec has the target reads the rule's point: NumpyActor equals Policy, both differ
    from the same weights without it, the checkpoint keeps the spec; a spec missing a parameter or of
    another game is refused."""
    game = envs.game_class("KickAndDefend-v0")
    heading = check_heading(game.ego_heading | {"target": game.target}, game.obs_dim)
    torch.manual_seed(0)
    policy = Policy(game.obs_dim, 17, [32, 32], mean_bound=0.4, heading=heading)
    with torch.no_grad():
        policy.obs_var.fill_(4.0)
    plain = Policy(game.obs_dim, 17, [32, 32], mean_bound=0.4, heading=game.ego_heading)
    plain.load_state_dict(policy.state_dict())
    _, obs = kd_obs()
    obs = obs.astype(np.float32)
    act = policy.act(obs)  # of order 1e-3 (the last layer's small init)
    np.testing.assert_allclose(NumpyActor(policy)(obs), act, atol=1e-7)
    assert np.abs(act - plain.act(obs)).max() > 1e-5  # without the rule: 6e-5 apart, 100x float32's rounding
    expected = with_heading_inputs(kd.with_target(obs, game.target), game.ego_heading)  # the rule first, then the turn
    np.testing.assert_allclose(with_heading_inputs(obs, heading), expected, atol=1e-6)
    path = str(tmp_path / "p.pt")
    save_policy(path, policy, env_id="KickAndDefend-v0", seat="agent0", action_bound=0.4)
    loaded, meta = load_policy(path)
    assert loaded.heading == heading == meta["heading"]
    with pytest.raises(ValueError, match="'target'"):
        check_heading(game.ego_heading | {"target": {"behind": 0.3}}, game.obs_dim)
    with pytest.raises(ValueError, match="KickAndDefend"):
        check_heading({"quat": 1, "vectors": [], "target": SPEC}, 380)


def test_ball_target_pays_the_kickers_own_step_toward_the_rules_point():
    """Game option ball_target: the approach term's rate is the kicker's centre of mass closing on
    target_point (from its torso's position at the step's end) per second; the info's term stays the
    rules'; it needs ball_progress and excludes ball_behind."""
    cls, n = envs.game_class("KickAndDefend-v0"), 4
    a = Arenas(cls(ball_progress=True, ball_target=True), n, nthread=1)
    a.seed(range(n))
    a.reset()
    q = place_ball(a, a.com[:, 0, :2] + np.array([[0.6, 0.0], [-0.5, 0.2], [0.2, 0.6], [1.5, -1.0]]))
    rng = np.random.default_rng(0)
    for _ in range(3):
        com0 = a.com[:, 0, :2].copy()
        _, _, _, _, info = a.step(*[rng.uniform(-1, 1, (n, d)) for d in a.act_dims])
        target = kd.target_point(a.qpos[:, q : q + 3], a.agent_qpos(0)[:, :2], **kd.TARGET)
        own = (np.linalg.norm(com0 - target, axis=1) - np.linalg.norm(a.com[:, 0, :2] - target, axis=1)) / a.physics.dt
        assert np.abs(own).min() > 1e-3
        np.testing.assert_allclose(a.game.term_rates["reward_ball_distance"][:, 0], own, atol=1e-9)
        ball = a.qpos[:, q : q + 2]
        np.testing.assert_allclose(info["reward_ball_distance"][:, 0], -np.linalg.norm(a.com[:, 0, :2] - ball, axis=1))
    with pytest.raises(ValueError, match="set ball_progress too"):
        cls(ball_target=True)
    with pytest.raises(ValueError, match="pick one"):
        cls(ball_progress=True, ball_target=True, ball_behind=0.5)
