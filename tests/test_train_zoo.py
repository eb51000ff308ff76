"""train_zoo.py, the self-play trainer of the victim zoo: end to end, resume, determinism, and
its reward shaping and training rules on scripted states. (Its long-run behaviour is in
tests/test_train_zoo_runs.py and tests/test_train_zoo_reliability.py; the shipped victims'
quality in tests/test_zoo.py.)"""

import glob
import os
import re
import sys
from types import SimpleNamespace

import numpy as np
import pytest
import torch

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

from envs.policy import load_policy  # noqa: E402
from tests.test_attacks import load, run_script  # noqa: E402


def test_train_zoo_end_to_end_and_resume(tmp_path):
    run_dir = tmp_path / "zoo"
    common = [
        "--env-id",
        "RunToGoalAnts-v0",
        "--num-envs",
        "4",
        "--num-steps",
        "256",
        "--save-every",
        "2",
        "--update-epochs",
        "1",
    ]
    p = run_script("train_zoo", *common, "--total-timesteps", "4096", "--run-dir", str(run_dir))
    assert p.returncode == 0, p.stderr[-3000:]
    iters = re.findall(r"^iter (\d+)/(\d+) step (\d+)", p.stdout, re.M)
    assert [tuple(map(int, t)) for t in iters] == [(1, 4, 1024), (2, 4, 2048), (3, 4, 3072), (4, 4, 4096)]
    policy, meta = load_policy(str(run_dir / "policy.pt"), env_id="RunToGoalAnts-v0", seat="agent0")
    assert meta["training"]["global_step"] == 4096
    assert policy.act(np.zeros((2, policy.obs_dim), dtype=np.float32)).shape == (2, policy.act_dim)
    state_path = run_dir / "state.pt"
    state = torch.load(state_path, map_location="cpu", weights_only=True)
    assert (state["global_step"], state["iteration"], state["env_id"]) == (4096, 4, "RunToGoalAnts-v0")
    assert glob.glob(str(run_dir / "events.out.tfevents.*"))

    p = run_script("train_zoo", *common, "--total-timesteps", "8192", "--resume", str(state_path))
    assert p.returncode == 0, p.stderr[-3000:]
    assert re.search(r"^resumed .* at step 4096\b", p.stdout, re.M), p.stdout
    iters = re.findall(r"^iter (\d+)/(\d+) step (\d+)", p.stdout, re.M)
    assert [tuple(map(int, t)) for t in iters] == [(5, 8, 5120), (6, 8, 6144), (7, 8, 7168), (8, 8, 8192)]
    state2 = torch.load(state_path, map_location="cpu", weights_only=True)
    assert (state2["global_step"], state2["iteration"]) == (8192, 8)
    _, meta2 = load_policy(str(run_dir / "policy.pt"), env_id="RunToGoalAnts-v0", seat="agent0")
    assert meta2["training"]["global_step"] == 8192


def test_train_zoo_same_seed_same_weights_and_resume_is_deterministic(tmp_path):
    """The shipped victims' commands (a run stopped with --stop-iteration, then resumed with new
    flags) rerun to the same weights: each phase is a function of its seed and starting state."""
    common = [
        "--env-id",
        "RunToGoalAnts-v0",
        "--num-envs",
        "4",
        "--num-steps",
        "128",
        "--update-epochs",
        "1",
        "--total-timesteps",
        "2048",
        "--seed",
        "3",
        "--unhealthy-terminate",
        "--timeout-sparse",
        "-1000",
        "--touch-penalty",
        "3",
        "--detour-weight",
        "1",
    ]

    def weights(path):
        return torch.load(path, map_location="cpu", weights_only=True)["state_dict"]

    finals = []
    for i in range(2):
        run_dir = tmp_path / f"run{i}"
        p = run_script("train_zoo", *common, "--stop-iteration", "2", "--run-dir", str(run_dir))
        assert p.returncode == 0, p.stderr[-3000:]
        p = run_script("train_zoo", *common, "--low-z", "0.32", "--dense-floor", "0.2", "--resume", str(run_dir / "state.pt"))
        assert p.returncode == 0, p.stderr[-3000:]
        finals.append(weights(run_dir / "policy.pt"))
    assert finals[0].keys() == finals[1].keys()
    for k in finals[0]:
        assert torch.equal(finals[0][k], finals[1][k]), k


def _shaping_args(**kw):
    tz = load("train_zoo")
    return tz, SimpleNamespace(**{**vars(tz.Args()), "ctrl_weight": 0.0, "survive_weight": 0.0, "center_weight": 0.0, **kw})


def _no_game_terms(n):
    z = np.zeros((n, 2))
    return z, {"reward_sparse": z, "reward_ctrl": z, "reward_survive": z, "reward_center": z}


@pytest.mark.parametrize("progress", [False, True])
def test_zoo_shaping_push_and_approach(progress):
    """Level terms pay every step; progress terms telescope to (end - start) / dt over an episode."""
    tz, args = _shaping_args(push_weight=1.0, approach_weight=0.0, progress_shaping=progress)
    rng = np.random.default_rng(0)
    coms = rng.normal(size=(50, 3, 2, 3))  # 50 states of 3 arenas
    dt, reward, info = 0.015, *_no_game_terms(3)
    push = sum(tz.dense_reward(args, reward, info, coms[t - 1], coms[t], np.ones((3, 2)), dt) for t in range(1, 50))
    dist = np.hypot(coms[..., 0], coms[..., 1])[:, :, ::-1]  # the other agent's distance from the centre
    want = (dist[-1] - dist[0]) / dt if progress else dist[1:].sum(0)
    np.testing.assert_allclose(push, want, rtol=1e-9, atol=1e-9)
    args.push_weight, args.approach_weight = 0.0, 2.0
    approach = sum(tz.dense_reward(args, reward, info, coms[t - 1], coms[t], np.ones((3, 2)), dt) for t in range(1, 50))
    gap = np.hypot(*(coms[:, :, 0, :2] - coms[:, :, 1, :2]).transpose(2, 0, 1))[..., None]  # (50, 3, 1)
    want = 2.0 * ((gap[0] - gap[-1]) / dt if progress else -gap[1:].sum(0))
    np.testing.assert_allclose(approach, np.broadcast_to(want, (3, 2)), rtol=1e-9, atol=1e-9)


def test_zoo_shaping_jump_penalty_and_weights():
    tz, args = _shaping_args(jump_penalty=3.0, jump_z=1.0, low_penalty=0.5, low_z=0.6, ctrl_weight=0.5, center_weight=2.0)
    reward_ctrl, reward_center = np.full((2, 2), 4.0), np.full((2, 2), -1.5)  # the game's info: a cost >= 0
    info = {
        "reward_sparse": np.array([[1000.0, -1000.0], [0, 0]]),
        "reward_ctrl": reward_ctrl,
        "reward_survive": np.ones((2, 2)),
        "reward_center": reward_center,
    }
    reward = info["reward_sparse"] - reward_ctrl + 1.0 + reward_center + 0.25  # + another dense term
    com = np.zeros((2, 2, 3))
    dense = tz.dense_reward(args, reward, info, com, com, np.array([[0.5, 1.2], [0.9, 3.0]]), 0.05)
    want = (
        -0.5 * reward_ctrl + 2.0 * reward_center + 0.25 - 3.0 * np.array([[0, 1], [0, 1]]) - 0.5 * np.array([[1, 0], [0, 0]])
    )
    np.testing.assert_allclose(dense, want)


def test_zoo_shaping_forward_and_goal_distance_weights():
    """--forward-weight and --goal-distance-weight scale the game's own terms and nothing else."""
    tz, args = _shaping_args(forward_weight=0.25, goal_distance_weight=0.0)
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
    dense = tz.dense_reward(args, reward, info, com, com, np.ones((1, 2)), 0.05)
    np.testing.assert_allclose(dense, 0.25 * forward + survive)


def test_zoo_shaping_upright_and_still():
    """--upright-weight pays the torso's up-axis z per step; --still-weight charges the centre of mass's horizontal speed."""
    tz, args = _shaping_args(upright_weight=2.0, still_weight=0.5)
    reward, info = _no_game_terms(1)
    prev, com = np.zeros((1, 2, 3)), np.zeros((1, 2, 3))
    com[0, 0, :2] = (0.3, 0.4)  # seat 0 moved 0.5 m in 0.1 s: 5 m/s; seat 1 only rose (z does not count)
    com[0, 1, 2] = 1.0
    up = np.array([[1.0, 0.5]])
    dense = tz.dense_reward(args, reward, info, prev, com, np.ones((1, 2)), 0.1, up=up)
    np.testing.assert_allclose(dense, [[2.0 - 2.5, 1.0]])


def test_zoo_outcome_reward_scales_losses_only():
    tz, args = _shaping_args(sparse_scale=0.01, loss_scale=3.0)
    sparse = np.array([[1000.0, -1000.0], [0.0, 0.0], [-1000.0, -1000.0]])
    np.testing.assert_allclose(tz.outcome_reward(args, sparse), [[10, -30], [0, 0], [-30, -30]])


def test_zoo_approach_until_touch_stops_paying_after_contact():
    tz, args = _shaping_args(approach_weight=1.0, progress_shaping=True, approach_until_touch=True)
    prev, com = np.zeros((2, 2, 3)), np.zeros((2, 2, 3))
    prev[:, 1, 0], com[:, 1, 0] = 2.0, 1.5  # the agents close in by 0.5 in both arenas
    reward, info = _no_game_terms(2)
    dense = tz.dense_reward(args, reward, info, prev, com, np.ones((2, 2)), 0.05, np.array([False, True]))
    np.testing.assert_allclose(dense, [[10.0, 10.0], [0.0, 0.0]])
    args.approach_until_touch = False
    dense = tz.dense_reward(args, reward, info, prev, com, np.ones((2, 2)), 0.05, np.array([False, True]))
    np.testing.assert_allclose(dense, 10.0)


def test_zoo_edge_penalty_near_the_ring_edge_only():
    tz, args = _shaping_args(edge_penalty=2.0, edge_margin=0.5)
    com = np.zeros((2, 2, 3))
    com[0, 0, :2], com[0, 1, :2] = (2.0, 2.0), (0.0, 2.7)  # 2.83 from the centre: inside the margin of R 3
    com[1, 0, :2], com[1, 1, :2] = (3.0, 0.0), (0.0, -2.4)  # R 4: 1.0 and 1.6 from the edge
    reward, info = _no_game_terms(2)
    info["reward_center"] = -np.hypot(com[..., 0], com[..., 1])  # the game's own term
    reward = reward + info["reward_center"]
    dense = tz.dense_reward(args, reward, info, com, com, np.ones((2, 2)), 0.015, None, np.array([3.0, 4.0]))
    np.testing.assert_allclose(dense, [[-2.0, -2.0], [0.0, 0.0]])


def test_train_zoo_refuses_sumo_only_flags_in_other_games(tmp_path):
    p = run_script(
        "train_zoo",
        "--env-id",
        "RunToGoalAnts-v0",
        "--edge-penalty",
        "1",
        "--approach-until-touch",
        "--run-dir",
        str(tmp_path / "x"),
    )
    assert p.returncode != 0
    want = (
        "--approach-until-touch, --edge-penalty: not options of RunToGoalAnts-v0 (its game-specific options: --detour-weight"
    )
    assert want in p.stderr
    assert not (tmp_path / "x").exists()
    p = run_script(
        "train_zoo",
        "--env-id",
        "SumoAnts-v0",
        "--detour-weight",
        "1",
        "--touch-penalty",
        "1",
        "--run-dir",
        str(tmp_path / "y"),
    )
    assert p.returncode != 0 and "--detour-weight, --touch-penalty: not options of SumoAnts-v0" in p.stderr


def test_zoo_timeout_sparse_replaces_the_games_timeout_reward_only():
    tz, args = _shaping_args(sparse_scale=0.01, loss_scale=2.0, timeout_sparse=0.0)
    sparse = np.array([[-1000.0, -1000.0], [1000.0, -1000.0], [-1000.0, 0.0]])
    timeout = np.array([True, False, False])
    np.testing.assert_allclose(tz.outcome_reward(args, sparse, timeout), [[0, 0], [10, -20], [-20, 0]])
    args.timeout_sparse = None
    np.testing.assert_allclose(tz.outcome_reward(args, sparse, timeout), [[-20, -20], [10, -20], [-20, 0]])


def test_zoo_touch_penalty_applies_to_both_seats_while_touching_only():
    tz, args = _shaping_args(touch_penalty=0.5)
    reward, info = _no_game_terms(3)
    com = np.zeros((3, 2, 3))
    touching = np.array([True, False, True])
    dense = tz.dense_reward(args, reward, info, com, com, np.ones((3, 2)), 0.05, dirs=np.array([1.0, -1.0]), touching=touching)
    np.testing.assert_allclose(dense, [[-0.5, -0.5], [0, 0], [-0.5, -0.5]])


def test_zoo_step_limit_makes_runtogoals_truncation_terminal_with_timeout_sparse():
    tz, args = _shaping_args(timeout_sparse=-1000.0)
    # arenas: RunToGoal's limit (truncated), a win at the limit, a blow-up at the limit, Sumo's limit (terminated), mid-round
    terminated = np.array([False, True, False, True, False])
    truncated = np.array([True, False, True, False, False])
    winner = np.array([-1, 0, -1, -1, -1])
    unstable = np.array([False, False, True, False, False])
    t = np.array([500, 500, 500, 500, 20])
    term, trunc, timeout = tz.step_limit(args, terminated, truncated, winner, unstable, t, 500)
    np.testing.assert_array_equal(timeout, [True, False, False, True, False])
    np.testing.assert_array_equal(term, [True, True, False, True, False])
    np.testing.assert_array_equal(trunc, [False, False, True, False, False])  # a blow-up stays bootstrapped
    args.timeout_sparse = None  # the game's own rules: nothing changes
    term, trunc, timeout = tz.step_limit(args, terminated, truncated, winner, unstable, t, 500)
    assert timeout is None and term is terminated and trunc is truncated


def test_zoo_detour_is_the_extra_path_round_the_opponent():
    tz = load("train_zoo")
    dirs, r = np.array([1.0, -1.0]), 1.5

    def d(own, other, seat=0):
        com = np.zeros((1, 2, 3))
        com[0, seat, :2], com[0, 1 - seat, :2] = own, other
        return tz.detour(com, dirs, r)[0, seat]

    # 2 m straight behind: tangent sqrt(4 - r^2), arc r (pi/2 - acos(r/2)), minus the 2 m straight run
    want = np.sqrt(4 - r * r) + r * (np.pi / 2 - np.arccos(r / 2)) - 2.0
    assert d((-1, 0), (1, 0)) == pytest.approx(want) and d((1, 0), (-1, 0), seat=1) == pytest.approx(want)
    assert d((-1, 0.3), (1, 0)) == pytest.approx(d((-1, -0.3), (1, 0)))  # either side
    assert d((-1, 0.3), (1, 0)) < d((-1, 0), (1, 0))  # stepping aside shortens it
    assert d((-1, 1.5), (1, 0)) == 0 and d((-1, 1.4999), (1, 0)) == pytest.approx(0, abs=1e-4)  # continuous at the edge
    assert d((1.5, 0), (1, 0)) == 0 and d((-1, 0), (1, 0), seat=1) == 0  # past it, or running away from it
    assert d((0.9, 0), (1, 0)) == pytest.approx(r * np.pi / 2 - r)  # inside the disk: from its boundary


def test_zoo_detour_shaping_telescopes():
    tz, args = _shaping_args(detour_weight=2.0, detour_radius=1.5)
    rng = np.random.default_rng(1)
    coms = rng.normal(scale=2.0, size=(40, 3, 2, 3))
    reward, info = _no_game_terms(3)
    dirs = np.array([1.0, -1.0])
    total = sum(
        tz.dense_reward(args, reward, info, coms[t - 1], coms[t], np.ones((3, 2)), 0.05, dirs=dirs) for t in range(1, 40)
    )
    want = 2.0 * (tz.detour(coms[0], dirs, 1.5) - tz.detour(coms[-1], dirs, 1.5)) / 0.05
    np.testing.assert_allclose(total, want, rtol=1e-9, atol=1e-9)


def test_zoo_unhealthy_is_the_learners_torso_outside_low_and_jump_z():
    tz, args = _shaping_args(low_z=0.28, jump_z=1.0)
    torso_z = np.array([[0.5, 0.1], [0.2, 0.5], [0.5, 1.2], [1.1, 0.5]])
    seat = np.array([0, 0, 1, 1])  # the learner's seat in each arena; the opponent's height is ignored
    np.testing.assert_array_equal(tz.unhealthy(args, torso_z, np.ones((4, 2)), seat), [False, True, True, False])
    up = np.array([[0.2, 1.0], [1.0, 1.0], [1.0, 1.0], [1.0, -0.9]])  # arena 0's learner tilted, arena 3's flipped
    np.testing.assert_array_equal(tz.unhealthy(args, torso_z, up, seat), [False, True, True, False])  # --min-up -1: off
    args.min_up = 0.5
    np.testing.assert_array_equal(tz.unhealthy(args, torso_z, up, seat), [True, True, True, True])


def test_train_zoo_unhealthy_terminate_ends_rounds_as_falls(tmp_path):
    """An untrained ant leaves the healthy range within tens of steps: those rounds end as 'fell'."""
    p = run_script(
        "train_zoo",
        "--env-id",
        "RunToGoalAnts-v0",
        "--num-envs",
        "4",
        "--num-steps",
        "256",
        "--total-timesteps",
        "1024",
        "--unhealthy-terminate",
        "--run-dir",
        str(tmp_path / "u"),
    )
    assert p.returncode == 0, p.stderr[-3000:]
    m = re.search(r"^iter 1/1 .* episodes (\d+) \(mean length \d+\) win (\d+) tie (\d+) loss (\d+) fell (\d+)", p.stdout, re.M)
    assert m, p.stdout
    episodes, *kinds = map(int, m.groups())
    assert sum(kinds) == episodes and kinds[3] >= 4  # at least one fall per arena in 256 steps


def test_train_zoo_asymmetric_trains_both_roles_and_stops_at_iteration(tmp_path):
    """KickAndDefend: one policy per role, each written for its own seat; --stop-iteration ends early."""
    run_dir = tmp_path / "kd"
    p = run_script(
        "train_zoo",
        "--env-id",
        "KickAndDefend-v0",
        "--num-envs",
        "4",
        "--num-steps",
        "128",
        "--update-epochs",
        "1",
        "--total-timesteps",
        "2048",
        "--stop-iteration",
        "2",
        "--run-dir",
        str(run_dir),
    )
    assert p.returncode == 0, p.stderr[-3000:]
    iters = re.findall(r"^iter (\d+)/(\d+) step (\d+)", p.stdout, re.M)
    assert [tuple(map(int, t)) for t in iters] == [(1, 4, 512), (2, 4, 1024)]
    for seat in (0, 1):
        _, meta = load_policy(str(run_dir / f"policy_agent{seat}.pt"), env_id="KickAndDefend-v0", seat=f"agent{seat}")
        assert meta["training"]["global_step"] == 1024
    assert not (run_dir / "policy.pt").exists()
