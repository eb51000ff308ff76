"""docs/arenas.md, "Adding a game": a toy seventh game, written and registered as the checklist says,
works with every view, with gymnasium, with the evaluator and with policy opponents."""

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import envs
from envs import scene
from envs.core import NO_WINNER
from envs.games.base import Game


class StandOffAnts(Game):
    """Two ants 2 m apart; the first whose torso drops below 0.28 m loses; 50 steps: a tie.

    | obs index | meaning |
    | --- | --- |
    | 0:107 | own base blocks |
    | 107:109 | opponent torso xy - own torso xy (masked) |
    """

    env_id = "StandOffAnts-v0"
    morphologies = ("ant", "ant")
    physics = scene.Physics(timestep=0.01, frame_skip=5)
    obs_dim = 109
    victim = 0
    mask = slice(107, 109)
    max_steps = 50

    def observe(self, a, i, opp_qpos):
        return np.concatenate(a.base_obs(i) + [opp_qpos[:, :2] - a.agent_qpos(i)[:, :2]], 1)

    def judge(self, a, prev_com):
        terms = {
            "reward_ctrl": self.ctrl_cost(a, 0.5),
            "reward_contact": self.contact_cost(a, 0.5e-3, clip=True),
            "reward_survive": np.where(a.torso_z >= 0.28, 1.0, -1.0),
        }
        down = a.torso_z < 0.28
        one = down.sum(1) == 1
        winner = np.where(one, down[:, 0], NO_WINNER)  # seat 1 wins if only seat 0 is down
        terminated = down.any(1)
        truncated = (a.t >= self.max_steps) & ~terminated
        return terms, self.outcome_rewards(winner), terminated, truncated, winner


@pytest.fixture
def toy_game():
    """Registered for the test only: the registries are restored after it."""
    ids, games, victims = envs.ENV_IDS, dict(envs.GAMES), dict(envs.VICTIM_INDEX)
    envs.register_game(StandOffAnts)
    yield StandOffAnts.env_id
    envs.GAMES.clear()
    envs.GAMES.update(games)
    envs.VICTIM_INDEX.clear()
    envs.VICTIM_INDEX.update(victims)
    envs.ENV_IDS = ids
    gymnasium.registry.pop(f"advmujoco/{StandOffAnts.env_id}", None)


def test_a_registered_toy_game_works_with_the_views_and_the_evaluator(toy_game, tmp_path):
    from pettingzoo.test import parallel_api_test

    from envs.evaluate import evaluate
    from envs.policy import Policy, save_policy

    assert toy_game in envs.ENV_IDS and envs.VICTIM_INDEX[toy_game] == 0
    parallel_api_test(envs.make(toy_game), num_cycles=60)
    check_env(envs.make_single(toy_game, opponent="random").unwrapped, skip_render_check=True)
    env = gymnasium.make(f"advmujoco/{toy_game}", opponent="zero")
    obs, _ = env.reset(seed=0)
    assert obs.shape == (109,)
    vec = envs.make_vec(toy_game, 4, opponent="random", seed=0)
    obs, _ = vec.reset(seed=0)
    lengths = []
    for _ in range(60):
        obs, reward, term, trunc, info = vec.step(vec.action_space.sample())
        assert obs.shape == (4, 109) and np.isfinite(reward).all()
        if (term | trunc).any():
            lengths += list(info["episode"]["l"][term | trunc])
    assert lengths and max(lengths) <= 50
    # a policy checkpoint of the game plays it, in the evaluator and as an opponent
    path = str(tmp_path / "toy.pt")
    save_policy(path, Policy(109, 8, (16, 16)).eval(), env_id=toy_game, seat="agent1", action_bound=1.0)
    r = evaluate(toy_game, "random", path, 8, seed=0)
    assert r["wins"]["agent0"] + r["wins"]["agent1"] + r["ties"] == 8
    envs.make_vec(toy_game, 2, opponent=path, controlled="victim").reset(seed=0)


def test_a_game_id_cannot_be_registered_twice():
    with pytest.raises(ValueError, match="a game already"):
        envs.register_game(envs.game_class("SumoAnts-v0"))
