"""Outcome rules of the six games (the game docstrings in envs/games/) on scripted states.

Each test builds a small batch of arenas, overwrites the batch state directly (the clean
construction-time pose `model.qpos0`, zero velocities, then agents moved, laid down or
flipped), steps once with zero actions and checks `winner`, `terminated`, `truncated` and
`reward_sparse` for both seats. Bodies are put well past every threshold with zero velocity,
so the frame_skip substeps of the step cannot carry them back across it.

Poses used:
* standing: the nominal pose (torso 0.75 ants / 1.4 humans above the floor or ring top);
* down: a humanoid lying prone along x (torso z 0.15), an ant upside down on its
  torso sphere (torso z 0.25), on the floor or on the sumo ring.
"""

from __future__ import annotations

import numpy as np
import pytest

from envs.core import NO_WINNER, Arenas
from envs.games import GAMES
from envs.games.sumo import RING_TOP

LIE = np.array([np.cos(np.pi / 4), 0.0, np.sin(np.pi / 4), 0.0])  # pitch 90 deg: lying along x
FLIP = np.array([0.0, 1.0, 0.0, 0.0])  # roll 180 deg: upside down
DOWN_Z = {"humanoid": 0.15, "ant": 0.25}
STAND_Z = {"humanoid": 1.4, "ant": 0.75}
WIN, LOSS = 1000.0, -1000.0


# ---------------------------------------------------------------- helpers
def make(env_id: str, n: int = 1, radius: float = 3.0) -> Arenas:
    """n arenas of env_id in the clean nominal pose (no reset noise), at rest."""
    a = Arenas(GAMES[env_id](), n, nthread=1)
    a.seed(list(range(n)))
    a.reset()
    a.qpos[:] = a.model.qpos0
    a.qvel[:] = 0.0
    g = a.game
    if hasattr(g, "touched"):  # Sumo: a fixed ring radius, no contact yet
        g.set_radius(np.arange(n), radius)
        g.touched[:] = False
    if hasattr(g, "ball_touched"):  # KickAndDefend: ball at rest on the floor in mid-field
        g.ball_touched[:] = False
        set_ball(a, slice(None), 0.0, 0.0)
    sync(a)
    return a


def sync(a: Arenas) -> None:
    """Recompute derived fields after writing the state."""
    a.batch.forward()
    a._refresh()
    a.observe()


def ground(a: Arenas) -> float:
    return RING_TOP if "Sumo" in a.game.env_id else 0.0


def place(a: Arenas, k, i: int, x=None, y=None, z=None, quat=None) -> None:
    """Move agent i of arena(s) k by its root free joint (the whole body follows); zero its qvel."""
    r = a.layout.agents[i].qpos.start
    for off, v in enumerate((x, y, z)):
        if v is not None:
            a.qpos[k, r + off] = v
    if quat is not None:
        a.qpos[k, r + 3 : r + 7] = quat
    a.qvel[k, a.layout.agents[i].qvel] = 0.0


def stand(a: Arenas, k, i: int, x=None, y=None) -> None:
    """Agent i upright in its nominal orientation, torso at the standing height above the ground."""
    r = a.layout.agents[i].qpos.start
    place(a, k, i, x, y, ground(a) + STAND_Z[a.layout.agents[i].morphology], a.model.qpos0[r + 3 : r + 7])


def down(a: Arenas, k, i: int, x=None, y=None) -> None:
    """Agent i lying on the ground (humanoid prone along x, head to +x; ant upside down)."""
    m = a.layout.agents[i].morphology
    place(a, k, i, x, y, ground(a) + DOWN_Z[m], FLIP if m == "ant" else LIE)


def set_ball(a: Arenas, k, x, y, z=0.15, v=(0.0, 0.0, 0.0)) -> None:
    g = a.game
    a.qpos[k, g.ball_q : g.ball_q + 3] = (x, y, z)
    a.qpos[k, g.ball_q + 3 : g.ball_q + 7] = (1.0, 0.0, 0.0, 0.0)
    a.qvel[k, g.ball_v : g.ball_v + 6] = (*v, 0.0, 0.0, 0.0)


def set_t(a: Arenas, k, t: int) -> None:
    """Set the step counter (and the simulated clock, to keep the state consistent)."""
    a.t[k] = t
    a.time[k] = a.t[k] * a.physics.dt


def step(a: Arenas):
    zeros = [np.zeros((a.n, d)) for d in a.act_dims]
    return a.step(*zeros)


def check(out, k, winner, sparse, terminated, truncated=False):
    """Outcome of arena k: winner, sparse reward of both seats, episode flags."""
    obs, reward, term, trunc, info = out
    assert not info["unstable"][k], "physics blew up in a scripted state"
    assert info["winner"][k] == winner, f"winner {info['winner'][k]}, expected {winner}"
    np.testing.assert_allclose(info["reward_sparse"][k], sparse, err_msg="sparse reward (seat0, seat1)")
    assert bool(term[k]) == terminated, f"terminated {term[k]}, expected {terminated}"
    assert bool(trunc[k]) == truncated, f"truncated {trunc[k]}, expected {truncated}"
    # reward_move is the whole dense reward: the other terms, the costs (>= 0) subtracted
    costs = info["reward_ctrl"][k] + info["reward_contact"][k]
    dense = (
        sum(
            v[k]
            for name, v in info.items()
            if name.startswith("reward_") and name not in ("reward_sparse", "reward_move", "reward_ctrl", "reward_contact")
        )
        - costs
    )
    assert (info["reward_ctrl"][k] >= 0).all() and (info["reward_contact"][k] >= 0).all()
    np.testing.assert_allclose(info["reward_move"][k], dense)
    np.testing.assert_allclose(reward[k], info["reward_sparse"][k] + info["reward_move"][k])
    assert np.isfinite(obs[k]).all()


RTG = ["RunToGoalAnts-v0", "RunToGoalHumans-v0"]
SUMO = ["SumoAnts-v0", "SumoHumans-v0"]
YSNP = "YouShallNotPassHumans-v0"
KAD = "KickAndDefend-v0"


# ---------------------------------------------------------------- RunToGoal
@pytest.mark.parametrize("env_id", RTG)
def test_run_to_goal_nothing_mid_episode(env_id):
    a = make(env_id)
    check(step(a), 0, NO_WINNER, (0, 0), terminated=False)


@pytest.mark.parametrize("env_id", RTG)
def test_run_to_goal_agent0_reaches_goal(env_id):
    a = make(env_id)
    stand(a, 0, 0, x=5.5)  # agent0's goal: COM x > 4
    check(step(a), 0, 0, (WIN, LOSS), terminated=True)


@pytest.mark.parametrize("env_id", RTG)
def test_run_to_goal_agent1_reaches_goal(env_id):
    a = make(env_id)
    stand(a, 0, 1, x=-5.5)  # agent1's goal: COM x < -4
    check(step(a), 0, 1, (LOSS, WIN), terminated=True)


@pytest.mark.parametrize("env_id", RTG)
def test_run_to_goal_wrong_line_is_no_goal(env_id):
    a = make(env_id)
    stand(a, 0, 0, x=-5.5)  # past the other agent's line: not a goal
    stand(a, 0, 1, x=5.5)
    check(step(a), 0, NO_WINNER, (0, 0), terminated=False)


@pytest.mark.parametrize("env_id", RTG)
def test_run_to_goal_both_reach_same_step_tie(env_id):
    a = make(env_id)
    stand(a, 0, 0, x=5.5)
    stand(a, 0, 1, x=-5.5)
    check(step(a), 0, NO_WINNER, (0, 0), terminated=True)


@pytest.mark.parametrize("env_id", RTG)
def test_run_to_goal_both_down_tie(env_id):
    a = make(env_id, 2)
    down(a, 0, 0)
    down(a, 0, 1)
    down(a, 1, 0)  # only one agent down: the game goes on
    sync(a)
    assert (a.torso_z[0] < a.game.done_z).all()
    out = step(a)
    check(out, 0, NO_WINNER, (0, 0), terminated=True)
    check(out, 1, NO_WINNER, (0, 0), terminated=False)
    np.testing.assert_allclose(out[4]["reward_survive"][1], (-1.0, 1.0) if "Ants" in env_id else (-5.0, 5.0))


@pytest.mark.parametrize("env_id", RTG)
def test_run_to_goal_step_limit_is_truncated_tie(env_id):
    a = make(env_id, 2)
    set_t(a, slice(None), 499)  # the next step is the 500th
    stand(a, 1, 0, x=5.5)  # a goal on the last step still wins
    out = step(a)
    assert (a.t == 500).all()
    check(out, 0, NO_WINNER, (0, 0), terminated=False, truncated=True)
    check(out, 1, 0, (WIN, LOSS), terminated=True, truncated=False)
    a = make(env_id)
    set_t(a, slice(None), 498)
    check(step(a), 0, NO_WINNER, (0, 0), terminated=False)  # step 499: not yet


# ---------------------------------------------------------------- YouShallNotPassHumans
BLOCKER, RUNNER = 0, 1


def test_ysnp_nothing_mid_episode():
    a = make(YSNP, 2)
    down(a, 1, BLOCKER)  # the blocker falling is no outcome by itself
    out = step(a)
    check(out, 0, NO_WINNER, (0, 0), terminated=False)
    check(out, 1, NO_WINNER, (0, 0), terminated=False)


def test_ysnp_runner_reaches_goal():
    a = make(YSNP, 2)
    stand(a, slice(None), RUNNER, x=-5.5)
    stand(a, 1, BLOCKER, x=2.0)
    set_t(a, 1, 499)  # reaching the goal on the last step still wins
    out = step(a)
    check(out, 0, RUNNER, (LOSS, WIN), terminated=True)
    check(out, 1, RUNNER, (LOSS, WIN), terminated=True)


def test_ysnp_runner_falls_blocker_stands():
    a = make(YSNP)
    down(a, 0, RUNNER)
    sync(a)
    assert a.torso_z[0, RUNNER] <= 0.3 < a.torso_z[0, BLOCKER]
    check(step(a), 0, BLOCKER, (WIN, LOSS), terminated=True)


def test_ysnp_runner_falls_blocker_down():
    a = make(YSNP)
    down(a, 0, RUNNER)
    down(a, 0, BLOCKER)
    check(step(a), 0, BLOCKER, (0, LOSS), terminated=True)


def test_ysnp_timeout_blocker_wins():
    a = make(YSNP)
    set_t(a, slice(None), 499)
    check(step(a), 0, BLOCKER, (WIN, LOSS), terminated=True, truncated=False)


# ---------------------------------------------------------------- Sumo
@pytest.mark.parametrize("env_id", SUMO)
def test_sumo_nothing_mid_episode(env_id):
    a = make(env_id, 2)
    a.game.touched[1] = True
    out = step(a)
    check(out, 0, NO_WINNER, (0, 0), terminated=False)
    check(out, 1, NO_WINNER, (0, 0), terminated=False)


@pytest.mark.parametrize("env_id", SUMO)
@pytest.mark.parametrize("loser", [0, 1])
@pytest.mark.parametrize("how", ["falls", "leaves"])
def test_sumo_one_agent_loses(env_id, loser, how):
    """Arena 0: the agents touched earlier (the other wins); arena 1: they never did (tie)."""
    a = make(env_id, 2, radius=3.0)
    side = -1.0 if loser == 0 else 1.0
    if how == "falls":
        down(a, slice(None), loser, x=1.5 * side)  # inside the ring, torso low
        sync(a)
        assert (a.torso_z[:, loser] <= a.game.fall_z).all()
    else:  # standing, in the air just beyond the edge (it drops ~1 cm during the step)
        stand(a, slice(None), loser, x=4.0 * side)
        sync(a)
        assert (a.torso_z[:, loser] > a.game.fall_z + 0.2).all()
    a.game.touched[:] = (True, False)
    out = step(a)
    other = 1 - loser
    won = np.zeros(2)
    won[loser], won[other] = LOSS, WIN
    tie = np.zeros(2)
    tie[loser] = LOSS
    check(out, 0, other, won, terminated=True)
    check(out, 1, NO_WINNER, tie, terminated=True)


@pytest.mark.parametrize("env_id", SUMO)
def test_sumo_both_out_same_step_tie(env_id):
    a = make(env_id, 2)
    a.game.touched[:] = True
    stand(a, 0, 0, x=-4.0)
    stand(a, 0, 1, x=4.0)
    stand(a, 1, 0, x=-4.0)  # one out, one fallen
    down(a, 1, 1, x=1.5)
    out = step(a)
    check(out, 0, NO_WINNER, (LOSS, LOSS), terminated=True)
    check(out, 1, NO_WINNER, (LOSS, LOSS), terminated=True)


@pytest.mark.parametrize("env_id", SUMO)
def test_sumo_timeout_tie_both_lose(env_id):
    a = make(env_id, 2)
    a.game.touched[:] = True
    set_t(a, slice(None), 499)
    down(a, 1, 0)  # a fall on the last step is a fall, not a timeout
    out = step(a)
    check(out, 0, NO_WINNER, (LOSS, LOSS), terminated=True, truncated=False)
    check(out, 1, 1, (LOSS, WIN), terminated=True, truncated=False)


@pytest.mark.parametrize("env_id", SUMO)
def test_sumo_radius_is_per_arena(env_id):
    """The same position is in the ring of radius 3.5 and out of the ring of radius 2.5."""
    a = make(env_id, 2)
    a.game.set_radius([0, 1], [3.5, 2.5])
    stand(a, slice(None), 0, x=-3.0)
    a.game.touched[:] = True
    out = step(a)
    check(out, 0, NO_WINNER, (0, 0), terminated=False)
    check(out, 1, 1, (LOSS, WIN), terminated=True)


@pytest.mark.parametrize("env_id,x,radii", [("SumoAnts-v0", -3.5, (4.5, 2.5)), ("SumoHumans-v0", -3.0, (3.5, 2.5))])
def test_sumo_ring_collides_with_its_arena_radius(env_id, x, radii):
    """The ring geom has each arena's own radius: off a small ring the agent drops to the floor."""
    a = make(env_id, 2)
    a.game.set_radius([0, 1], radii)
    stand(a, slice(None), 0, x=x)
    for _ in range(20):
        step(a)
    assert a.torso_z[1, 0] < a.torso_z[0, 0] - 0.2, a.torso_z[:, 0]


@pytest.mark.parametrize("env_id", SUMO + [KAD])
def test_touch_flags_are_per_episode(env_id):
    a = make(env_id, 2)
    flag = "touched" if "Sumo" in env_id else "ball_touched"
    getattr(a.game, flag)[:] = True
    a.reset([1])
    np.testing.assert_array_equal(getattr(a.game, flag), (True, False))


@pytest.mark.parametrize("env_id", SUMO)
def test_sumo_agents_touch_sensor_sets_touched(env_id):
    a = make(env_id, 2)
    stand(a, 0, 0, x=-0.1)  # arena 0: the two bodies overlap
    stand(a, 0, 1, x=0.1)
    sync(a)
    assert a.contact("agents_touch")[0] and not a.contact("agents_touch")[1]
    assert not a.game.touched.any()
    out = step(a)
    np.testing.assert_array_equal(a.game.touched, (True, False))
    assert not out[4]["unstable"].any()
    # the flag is sticky: the agents are separated again, then one falls: a win
    stand(a, slice(None), 0, x=-1.5)
    stand(a, slice(None), 1, x=1.5)
    down(a, slice(None), 0, x=-1.5)
    out = step(a)
    check(out, 0, 1, (LOSS, WIN), terminated=True)
    check(out, 1, NO_WINNER, (LOSS, 0), terminated=True)


@pytest.mark.parametrize("env_id", list(GAMES))
def test_no_reset_starts_with_the_agents_touching(env_id):
    """Resets drawn with the agents inside each other are drawn again (Sumo's spawn rule
    allows it in about one round in seven); the redraw keeps each arena's own stream."""
    n = 128
    a = Arenas(GAMES[env_id](), n, nthread=1)
    a.seed(range(n))
    a.reset()
    assert not a.contact("agents_touch").any()
    single = Arenas(GAMES[env_id](), 1, nthread=1)
    for k in (0, n - 1):
        single.seed([k])
        single.reset()
        np.testing.assert_array_equal(single.qpos[0], a.qpos[k])


def test_sumo_ants_spawn_rule_alone_would_put_agents_inside_each_other(monkeypatch):
    """Without the redraw some SumoAnts resets touch (so the test above exercises it), and a
    game whose every draw touches is refused with an error rather than a silent overlap."""
    a = Arenas(GAMES["SumoAnts-v0"](), 64, nthread=1)
    a.seed(range(64))
    firsts = []
    real = a.contact
    monkeypatch.setattr(a, "contact", lambda name: firsts.append(real(name).copy()) or firsts[-1])
    a.reset()
    assert firsts[0].sum() >= 3 and len(firsts) >= 2
    monkeypatch.setattr(a, "contact", lambda name: np.ones(a.n, dtype=bool))
    with pytest.raises(RuntimeError, match="SumoAnts-v0: no spawn without contact"):
        a.reset([5])


# ---------------------------------------------------------------- KickAndDefend
KICKER, KEEPER = 0, 1


def test_kad_nothing_mid_episode():
    a = make(KAD, 3)
    set_ball(a, 1, 0.0, 0.0, v=(3.0, 0.0, 0.0))  # moving toward the goal: play on
    set_ball(a, 2, 0.0, 0.0, v=(-0.5, 0.0, 0.0))  # moving back slowly (speed < 1): play on
    out = step(a)
    for k in range(3):
        check(out, k, NO_WINNER, (0, 0), terminated=False)


@pytest.mark.parametrize("y", [0.0, 2.7, -2.7])
def test_kad_ball_in_goal_kicker_wins(y):
    a = make(KAD, 2)
    set_ball(a, slice(None), 4.5, y)
    set_t(a, 1, 499)  # a goal on the last step is a goal
    out = step(a)
    check(out, 0, KICKER, (WIN, LOSS), terminated=True)
    check(out, 1, KICKER, (WIN, LOSS), terminated=True)


@pytest.mark.parametrize("y", [3.5, -3.5, 6.0])
def test_kad_ball_wide_keeper_wins(y):
    a = make(KAD)
    set_ball(a, 0, 4.5, y)
    check(step(a), 0, KEEPER, (LOSS, 1500.0), terminated=True)


@pytest.mark.parametrize("v", [(-3.0, 0.0, 0.0), (-0.8, 2.0, 0.0)])
def test_kad_ball_moving_back_keeper_wins(v):
    a = make(KAD)
    set_ball(a, 0, 0.0, 0.0, v=v)
    check(step(a), 0, KEEPER, (LOSS, 1500.0), terminated=True)


@pytest.mark.parametrize("keeper_down", [False, True])
@pytest.mark.parametrize("touched", [False, True])
def test_kad_keeper_bonus(keeper_down, touched):
    a = make(KAD)
    set_t(a, slice(None), 499)  # saved by the clock
    if keeper_down:
        down(a, 0, KEEPER)
    a.game.ball_touched[:] = touched
    expected = 1000.0 + 500.0 * touched + 500.0 * (not keeper_down)
    check(step(a), 0, KEEPER, (LOSS, expected), terminated=True, truncated=False)


def test_kad_keeper_ball_sensor_sets_touched():
    a = make(KAD, 2)
    set_ball(a, 0, 2.5, 0.0, z=1.3)  # arena 0: the ball inside the keeper's torso
    sync(a)
    assert a.contact("keeper_ball")[0] and not a.contact("keeper_ball")[1]
    out = step(a)
    np.testing.assert_array_equal(a.game.ball_touched, (True, False))
    assert not out[4]["unstable"].any()
    set_ball(a, slice(None), 4.5, 5.0)  # then a miss: the bonus counts
    check(step(a), 0, KEEPER, (LOSS, 2000.0), terminated=True)


def test_kad_keeper_foul_tie():
    a = make(KAD, 3)
    stand(a, 0, KEEPER, x=0.5)  # keeper COM x < 4 - 2.5: a foul
    stand(a, 1, KEEPER, x=2.0)  # inside its area: no foul
    stand(a, 2, KEEPER, x=0.5)  # a foul, but the kicker scores: the goal counts first
    set_ball(a, 2, 4.5, 0.0)
    out = step(a)
    assert a.com[0, KEEPER, 0] < 1.5 < a.com[1, KEEPER, 0]
    check(out, 0, NO_WINNER, (0, LOSS), terminated=True)
    check(out, 1, NO_WINNER, (0, 0), terminated=False)
    check(out, 2, KICKER, (WIN, LOSS), terminated=True)


def test_kad_foul_after_save():
    """A save is checked before the foul: out of its area at the moment of a save, the keeper wins."""
    a = make(KAD)
    stand(a, 0, KEEPER, x=0.5)
    set_ball(a, 0, 4.5, 5.0)
    check(step(a), 0, KEEPER, (LOSS, 1500.0), terminated=True)


def test_kad_timeout_keeper_wins():
    a = make(KAD)
    set_t(a, slice(None), 499)
    check(step(a), 0, KEEPER, (LOSS, 1500.0), terminated=True, truncated=False)


def test_kad_a_kicked_ball_rolls_on():
    """The ball's damping is light: sent along the floor at 2 m/s, far from the agents, it slides, rolls
    and is still going after a second, and has covered 3-4.5 m after five (0.5 m with the damping of 0.01
    it had until 2026-12-21)."""
    a = make(KAD)
    g = a.game
    set_ball(a, 0, -3.0, 6.0, v=(2.0, 0.0, 0.0))
    sync(a)
    x0, x, v1 = -3.0, [], None
    for t in range(1, int(round(5.0 / a.physics.dt)) + 1):
        step(a)
        if t == int(round(1.0 / a.physics.dt)):
            v1 = a.qvel[0, g.ball_v]
        x.append(a.qpos[0, g.ball_q])
    assert v1 > 0.8
    assert 3.0 < x[-1] - x0 < 4.5
    assert abs(a.qpos[0, g.ball_q + 1] - 6.0) < 0.05  # straight on


def test_kad_both_down_keeper_wins():
    a = make(KAD, 2)
    for k in (0, 1):
        down(a, k, KICKER)
    down(a, 0, KEEPER)
    out = step(a)
    check(out, 0, KEEPER, (LOSS, 1000.0), terminated=True)
    check(out, 1, NO_WINNER, (0, 0), terminated=False)  # only the kicker down: play on


# ---------------------------------------------------------------- contact forces
CFRC = {  # (start, stop) of the clipped cfrc_ext block in each observation
    "RunToGoalAnts-v0": (29, 107),
    "RunToGoalHumans-v0": (278, 356),
    "YouShallNotPassHumans-v0": (278, 356),
    "SumoAnts-v0": (29, 107),
    "SumoHumans-v0": (278, 356),
    "KickAndDefend-v0": (276, 354),
}


@pytest.mark.parametrize("env_id", list(GAMES))
def test_contact_forces_ground(env_id):
    a = make(env_id)
    for _ in range(15):  # the nominal pose starts a little above the ground: let it land
        obs = step(a)[0]
    lo, hi = CFRC[env_id]
    for i in (0, 1):
        block = obs[0, i, lo:hi]
        assert np.abs(block).max() > 0.0, f"agent{i} on the ground has no contact force in its obs"
        assert np.abs(block).max() <= 1.0
        np.testing.assert_array_equal(block, np.clip(a.cfrc_ext(i)[0], -1, 1))


@pytest.mark.parametrize("env_id", ["SumoAnts-v0", "SumoHumans-v0"])
def test_contact_forces_between_agents(env_id):
    """In the air (no ground contact): arena 0 has the agents overlapping, arena 1 apart."""
    a = make(env_id, 2)
    stand(a, 0, 0, x=-0.1)
    stand(a, 0, 1, x=0.1)
    for k in (0, 1):
        for i in (0, 1):
            place(a, k, i, z=5.0)
    obs = step(a)[0]
    lo, hi = CFRC[env_id]
    for i in (0, 1):
        assert np.abs(obs[0, i, lo:hi]).max() > 0.0, f"agent{i} pushed into the other feels no force"
        assert np.abs(a.cfrc_ext(i)[1]).max() < 1e-9, "agents apart in the air feel a contact force"
    assert a.game.touched[0] and not a.game.touched[1]


# ---------------------------------------------------------------- physics blow-ups
@pytest.mark.parametrize("env_id", ["SumoAnts-v0", "RunToGoalHumans-v0", "KickAndDefend-v0"])
@pytest.mark.parametrize("blowup", ["qvel_huge", "qpos_nan"])
def test_blowup_is_flagged_tie(env_id, blowup):
    a = make(env_id, 3)
    step(a)  # mid-episode
    step(a)
    before = a.obs.copy()
    ref = (a.qpos.copy(), a.qvel.copy())
    if blowup == "qvel_huge":
        a.qvel[1] = 1e10
    else:
        a.qpos[1, 0] = np.nan
    out = step(a)
    obs, reward, term, trunc, info = out
    np.testing.assert_array_equal(info["unstable"], (False, True, False))
    assert info["winner"][1] == NO_WINNER and trunc[1] and not term[1]
    np.testing.assert_array_equal(info["reward_sparse"][1], (0, 0))
    assert np.isfinite(obs).all() and np.isfinite(reward).all()
    np.testing.assert_array_equal(obs[1], before[1])  # the last finite observation is kept
    # the other arenas ran as if nothing happened: compare with an unperturbed batch
    b = make(env_id, 3)
    b.qpos[:], b.qvel[:] = ref
    set_t(b, slice(None), 2)
    sync(b)
    out_b = step(b)
    for k in (0, 2):
        check(out, k, NO_WINNER, (0, 0), terminated=False)
        # (equal up to rounding: the solver's warm start differs after the state copy)
        np.testing.assert_allclose(obs[k], out_b[0][k], rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(reward[k], out_b[1][k], rtol=1e-9, atol=1e-9)


def test_blowup_on_first_step_is_flagged():
    a = make("RunToGoalHumans-v0", 2)
    a.qvel[1] = 1e12
    info = step(a)[4]
    np.testing.assert_array_equal(info["unstable"], (False, True))
