"""train_zoo.py, the self-play trainer of the victim zoo: end to end, resume, determinism, and
its training rules on scripted states (the reward shaping, the game options, is in
tests/test_shaping.py). (Its long-run behaviour is in
tests/test_train_zoo_runs.py and tests/test_train_zoo_reliability.py; the shipped victims'
quality in tests/test_zoo.py.)"""

import glob
import os
import re
import sys
from types import SimpleNamespace

import numpy as np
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


def _trainer_args(**kw):
    tz = load("train_zoo")
    return tz, SimpleNamespace(**{**vars(tz.Args()), **kw})


def test_zoo_outcome_reward_scales_losses_only():
    tz, args = _trainer_args(sparse_scale=0.01, loss_scale=3.0)
    sparse = np.array([[1000.0, -1000.0], [0.0, 0.0], [-1000.0, -1000.0]])
    np.testing.assert_allclose(tz.outcome_reward(args, sparse), [[10, -30], [0, 0], [-30, -30]])


def test_zoo_dense_weight_anneals_to_its_floor_and_the_outcome_gets_the_rest():
    tz, args = _trainer_args(dense_anneal_frac=0.5, dense_floor=0.2)
    c = [tz.dense_weight(args, p) for p in (0.0, 0.25, 0.4, 0.5, 1.0)]
    np.testing.assert_allclose(c, [1.0, 0.5, 0.2, 0.2, 0.2])
    _, held = _trainer_args(dense_anneal_frac=0.01, dense_floor=1.0)  # the outcome never counts
    assert [tz.dense_weight(held, p) for p in (0.0, 0.5, 1.0)] == [1.0, 1.0, 1.0]
    _, none = _trainer_args(dense_anneal_frac=0.0, dense_floor=0.0)  # the outcome alone from the start
    assert tz.dense_weight(none, 0.0) == 0.0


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
    want = "--approach-until-touch, --edge-penalty: not options of RunToGoalAnts-v0 (its options: --ctrl-weight"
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
    tz, args = _trainer_args(sparse_scale=0.01, loss_scale=2.0, timeout_sparse=0.0)
    sparse = np.array([[-1000.0, -1000.0], [1000.0, -1000.0], [-1000.0, 0.0]])
    timeout = np.array([True, False, False])
    np.testing.assert_allclose(tz.outcome_reward(args, sparse, timeout), [[0, 0], [10, -20], [-20, 0]])
    args.timeout_sparse = None
    np.testing.assert_allclose(tz.outcome_reward(args, sparse, timeout), [[-20, -20], [10, -20], [-20, 0]])


def test_zoo_step_limit_makes_runtogoals_truncation_terminal_with_timeout_sparse():
    tz, args = _trainer_args(timeout_sparse=-1000.0)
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


def test_zoo_unhealthy_is_the_learners_torso_outside_low_and_jump_z():
    tz, args = _trainer_args(low_z=0.28, jump_z=1.0)
    torso_z = np.array([[0.5, 0.1], [0.2, 0.5], [0.5, 1.2], [1.1, 0.5]])
    seat = np.array([0, 0, 1, 1])  # the learner's seat in each arena; the opponent's height is ignored
    np.testing.assert_array_equal(tz.unhealthy(args, torso_z, seat), [False, True, True, False])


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
        "--dense-floor",
        "1.0",
        "--run-dir",
        str(tmp_path / "u"),
    )
    assert p.returncode == 0, p.stderr[-3000:]
    assert "the outcome reward has weight 0 in this run" in p.stdout  # --dense-floor 1.0 says so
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
    # each role's learner has its own tally, and the two add up to the iteration's rounds
    counted = 0
    for line in re.findall(r"^iter .*$", p.stdout, re.M):
        episodes = int(re.search(r"episodes (\d+)", line).group(1))
        roles = dict(re.findall(r"\| (agent[01]) win [\d.]+\((\d+)\)", line))
        assert sum(map(int, roles.values())) == episodes, line
        for seat, n in roles.items():  # and each role's opponents add up to its rounds
            assert sum(int(m) for m in re.findall(rf"{seat}_\w+:[\d.]+\((\d+)\)", line)) == int(n), line
        counted += episodes
    assert counted > 0
    for seat in (0, 1):
        _, meta = load_policy(str(run_dir / f"policy_agent{seat}.pt"), env_id="KickAndDefend-v0", seat=f"agent{seat}")
        assert meta["training"]["global_step"] == 1024
    assert not (run_dir / "policy.pt").exists()


def test_train_zoo_frozen_role_keeps_its_weights_and_gives_every_arena_to_the_other(tmp_path):
    """--frozen-role 1 (KickAndDefend's keeper), from a resumed two-role run: the keeper's weights and
    statistics stay as saved, its pool stops growing, and every round is the kicker's; refused where
    a game has one role."""
    run_dir = tmp_path / "kd"
    small = ("--num-envs", "4", "--num-steps", "64", "--update-epochs", "1", "--snapshot-every", "1")
    p = run_script("train_zoo", "--env-id", "KickAndDefend-v0", *small, "--total-timesteps", "2048",
                   "--stop-iteration", "2", "--run-dir", str(run_dir))  # fmt: skip
    assert p.returncode == 0, p.stderr[-3000:]
    before = torch.load(run_dir / "state.pt", weights_only=True)
    p = run_script("train_zoo", "--resume", str(run_dir / "state.pt"), "--frozen-role", "1", "--stop-iteration", "5")
    assert p.returncode == 0, p.stderr[-3000:]
    after = torch.load(run_dir / "state.pt", weights_only=True)
    assert after["iteration"] == 5
    for k, v in before["agents"][1].items():
        assert torch.equal(after["agents"][1][k], v), k
    assert after["obs_rms"][1]["count"] == before["obs_rms"][1]["count"]
    assert len(after["pools"][1]) == len(before["pools"][1]) == 2
    assert len(after["pools"][0]) == 5
    w = "actor_mean.0.weight"
    assert not torch.equal(after["agents"][0][w], before["agents"][0][w])
    lines = re.findall(r"^iter [345]/.*$", p.stdout, re.M)
    assert len(lines) == 3
    rounds = 0
    for line in lines:
        episodes = int(re.search(r"episodes (\d+)", line).group(1))
        assert "agent1_" not in line and "| agent1 win" not in line, line
        if episodes:
            assert int(re.search(r"\| agent0 win [\d.]+\((\d+)\)", line).group(1)) == episodes, line
        rounds += episodes
    assert rounds > 0
    bad = run_script("train_zoo", "--env-id", "SumoHumans-v0", "--frozen-role", "0", "--run-dir", str(tmp_path / "s"))
    assert bad.returncode != 0 and "--frozen-role 0: a symmetric game has one role" in bad.stderr
    assert not (tmp_path / "s").exists()
