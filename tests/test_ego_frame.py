"""The ego frame (envs.policy.ego_frame): a KickAndDefend observation of a scene turned about z
reads, in the player's own heading frame, as the unturned scene's."""

import numpy as np
import pytest
import torch

import envs
from envs.core import Arenas
from envs.policy import Policy, add_heading_inputs, check_heading, ego_frame, heading_inputs, with_heading_inputs


def quat_mul(p, q):
    """Hamilton product of (N, 4) quaternions (w, x, y, z)."""
    pw, pv, qw, qv = p[:, :1], p[:, 1:], q[:, :1], q[:, 1:]
    return np.concatenate([pw * qw - (pv * qv).sum(1, keepdims=True), pw * qv + qw * pv + np.cross(pv, qv)], 1)


def turned_scene(seed: int = 0, steps: int = 40):
    """Two arenas of KickAndDefend-v0: arena 0 after `steps` steps of random actions, arena 1 the
    same state turned about the world's z axis through the origin by 0.3, 1.9, -2.6 (one per
    call of the inner loop); yields (obs of arena 0, obs of arena 1, unclipped contact forces
    of both arenas' kickers) for each turn."""
    game = envs.game_class("KickAndDefend-v0")()
    a = Arenas(game, num_arenas=2, nthread=1)
    a.seed([seed, seed + 1])
    a.reset()
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        a.step(*(rng.uniform(-0.4, 0.4, (2, a.act_dims[i])) for i in (0, 1)))
    m = a.model
    free = [j for j in range(m.njnt) if m.jnt_type[j] == 0]  # the two torsos and the ball
    for angle in (0.3, 1.9, -2.6):
        c, s = np.cos(angle), np.sin(angle)
        qpos, qvel = a.qpos[0].copy(), a.qvel[0].copy()
        for j in free:
            p, v = m.jnt_qposadr[j], m.jnt_dofadr[j]
            x, y = qpos[p], qpos[p + 1]
            qpos[p], qpos[p + 1] = c * x - s * y, s * x + c * y
            r = np.array([[np.cos(angle / 2), 0, 0, np.sin(angle / 2)]])
            qpos[p + 3 : p + 7] = quat_mul(r, qpos[None, p + 3 : p + 7])[0]
            vx, vy = qvel[v], qvel[v + 1]  # a free joint's linear velocity is in world axes, its angular in the body's
            qvel[v], qvel[v + 1] = c * vx - s * vy, s * vx + c * vy
        a.qpos[1], a.qvel[1], a.ctrl[1] = qpos, qvel, a.ctrl[0]
        a.qpos[0], a.qvel[0] = a.qpos[0].copy(), a.qvel[0].copy()
        a.batch.forward(np.arange(2))
        a._refresh()
        obs = a.observe()
        yield obs[0].copy(), obs[1].copy(), a.cfrc.copy()


def test_a_turned_scene_reads_as_the_unturned_one_in_the_ego_frame():
    """Every entry but the goal's (world-fixed) and clipped contact forces agrees after the turn in
    the ego frame, and most differ in world axes (so the check bites); numpy and torch alike."""
    spec = envs.game_class("KickAndDefend-v0").ego_heading
    assert check_heading(spec, 384) == spec
    for o0, o1, cfrc in turned_scene():
        e0, e1 = ego_frame(o0, spec), ego_frame(o1, spec)
        keep = np.ones(384, dtype=bool)
        keep[381:384] = False  # goal x - ball x, 3 - ball y, -3 - ball y: the goal did not turn with the scene
        clipped = np.abs(cfrc).max(0) >= 1.0  # (2, 78): a component clipped in either arena
        for seat in (0, 1):
            own = np.zeros(384, dtype=bool)
            own[276:354] = clipped[seat].reshape(13, 2, 3).any(2).repeat(3, 1).ravel()  # whole turned triples
            k = keep & ~own
            np.testing.assert_allclose(e1[seat, k], e0[seat, k], atol=1e-6, rtol=1e-6)
            assert (~own[276:354]).sum() >= 6  # some contact forces were compared
            moved = np.abs(o1[seat] - o0[seat]) > 1e-3
            assert moved[k].sum() > 100  # in world axes they differ
        np.testing.assert_allclose(ego_frame(torch.tensor(o1), spec).numpy(), e1, atol=1e-12)
        # the own tilt has no yaw and w >= 0; the heading's cosine and sine are the world's
        assert np.allclose(e1[:, 4], 0.0, atol=1e-9) and (e1[:, 1] >= 0).all()
        np.testing.assert_allclose(with_heading_inputs(o1, spec)[:, 384:], heading_inputs(o1, spec), atol=0)
        assert with_heading_inputs(o1, spec).shape == (2, 386)


def test_an_ego_policy_from_a_world_one_acts_alike_facing_x():
    """add_heading_inputs with the ego spec: facing +x (no yaw) the observation is unchanged, so the
    same actions; turned, the actions are those of the unturned scene (the world-frame policy's
    are not), for a policy blind to the goal's entries and the contact forces, which the turn
    of the scene does not turn alike (the goal stays, clipped components)."""
    spec = envs.game_class("KickAndDefend-v0").ego_heading
    torch.manual_seed(0)
    base = Policy(384, 17, (32, 16), mean_bound=0.4)
    with torch.no_grad():
        base.actor_mean[-1].weight.normal_(0, 0.5)
        base.actor_mean[0].weight[:, 276:354] = 0.0
        base.actor_mean[0].weight[:, 381:384] = 0.0
    ego = add_heading_inputs(base, spec)
    o0, o1, _ = next(turned_scene(seed=3))
    facing_x = o0.copy()
    facing_x[:, 1:5] = [1.0, 0.0, 0.0, 0.0]
    np.testing.assert_allclose(ego.act(facing_x), base.act(facing_x), atol=1e-6)
    np.testing.assert_allclose(ego.act(o1), ego.act(o0), atol=1e-5)
    assert np.abs(base.act(o1) - base.act(o0)).max() > 10 * np.abs(ego.act(o1) - ego.act(o0)).max()
    with pytest.raises(ValueError, match="facing"):
        add_heading_inputs(base, spec, start_yaw=np.pi / 2)
    for bad in ({**spec, "ego": {"quats": [381], "xy": [], "inertias": []}}, {**spec, "ego": {"xy": []}}):
        with pytest.raises(ValueError):
            check_heading(bad, 384)


def test_an_ego_policy_from_a_world_one_facing_back_acts_alike_facing_minus_x():
    """A seat that starts facing -x (the keeper): with start_yaw pi the converted policy acts as
    the world-frame one on every observation whose body faces -x exactly (yaw pi, any tilt),
    each input it reads carried, and the plain yaw-0 conversion would not."""
    spec = envs.game_class("KickAndDefend-v0").ego_heading
    torch.manual_seed(1)
    base = Policy(384, 17, (32, 16), mean_bound=0.4)
    with torch.no_grad():
        base.actor_mean[-1].weight.normal_(0, 0.5)
        base.obs_mean.normal_(0, 0.3)
        base.obs_var.uniform_(0.5, 2.0)
    back, plain = add_heading_inputs(base, spec, start_yaw=np.pi), add_heading_inputs(base, spec)
    o0, _, _ = next(turned_scene(seed=5))
    rng = np.random.default_rng(0)
    obs = np.repeat(o0, 2, axis=0) + rng.normal(0, 0.2, (4, 384))  # both seats twice, jittered
    tilt = np.column_stack([np.ones(4), rng.normal(0, 0.15, (4, 2)), np.zeros(4)])  # no twist about z
    tilt /= np.linalg.norm(tilt, axis=1, keepdims=True)
    obs[:, 1:5] = quat_mul(np.tile([[0.0, 0.0, 0.0, 1.0]], (4, 1)), tilt)  # yaw pi, tilted
    np.testing.assert_allclose(back.act(obs), base.act(obs), atol=1e-5)
    assert np.abs(plain.act(obs) - base.act(obs)).max() > 1e-2


def yaw_of(quats):
    """(N,) the yaw (radians, in (-pi, pi]) of the twist about z of (N, 4) quaternions (w, x, y, z)."""
    return np.arctan2(np.sin(2 * np.arctan2(quats[:, 3], quats[:, 0])), np.cos(2 * np.arctan2(quats[:, 3], quats[:, 0])))


def test_the_bearing_frame_reads_the_yaw_off_the_pairs_bearing_clipped_and_offset():
    """ego["toward"] (the ball's offset here): with no clip and no offset the pair reads straight ahead
    and the own torso's yaw as its yaw off the pair's bearing, and a turned scene reads as the unturned
    one; clipped to `within` and offset by `yaw`, the torso's yaw reads yaw + clip(yaw off the bearing);
    at within 0 and yaw 0 it is the heading frame; numpy and torch alike; bad specs refused."""
    spec = envs.game_class("KickAndDefend-v0").ego_heading
    plain = {**spec, "ego": {**spec["ego"], "toward": 378, "within": np.pi, "yaw": 0.0}}
    assert check_heading(plain, 384) == plain
    for o0, o1, cfrc in turned_scene(seed=2):
        bearing = np.arctan2(o1[:, 379], o1[:, 378])
        off = yaw_of(o1[:, 1:5]) - bearing
        off = np.arctan2(np.sin(off), np.cos(off))
        assert np.abs(off).max() > 0.3  # the pair is off the torso's heading, so the frames differ
        e0, e1 = ego_frame(o0, plain), ego_frame(o1, plain)
        np.testing.assert_allclose(e1[:, 379], 0.0, atol=1e-9)
        np.testing.assert_allclose(e1[:, 378], np.hypot(o1[:, 378], o1[:, 379]), atol=1e-9)
        np.testing.assert_allclose(yaw_of(e1[:, 1:5]), off, atol=1e-9)
        assert (e1[:, 1] >= 0).all()
        keep = np.ones(384, dtype=bool)
        keep[276:354] = False  # contact forces: clipped per component
        keep[381:384] = False  # the goal did not turn with the scene
        np.testing.assert_allclose(e1[:, keep], e0[:, keep], atol=1e-6, rtol=1e-6)
        for within, yaw in ((0.2, 0.47), (1.0, -0.3)):
            s = {**plain, "ego": {**plain["ego"], "within": within, "yaw": yaw}}
            e = ego_frame(o1, s)
            np.testing.assert_allclose(yaw_of(e[:, 1:5]), yaw + np.clip(off, -within, within), atol=1e-9)
            np.testing.assert_allclose(ego_frame(torch.tensor(o1), s).numpy(), e, atol=1e-12)
        torso = {**plain, "ego": {**plain["ego"], "within": 0.0}}
        np.testing.assert_allclose(ego_frame(o1, torso), ego_frame(o1, spec), atol=1e-9)
    for bad in ({**plain, "ego": {**plain["ego"], "toward": 383}}, {**plain, "ego": {**spec["ego"], "toward": 378}}):
        with pytest.raises(ValueError):
            check_heading(bad, 384)
