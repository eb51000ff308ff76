"""train_zoo.py's reliability: its fixed opponents act as the evaluator's agents of the same seat
do, and bad sizes, counts and opponent specs are refused at start-up with a one-line error,
before any training or run folder."""

import importlib.util
import os
import subprocess
import sys

import numpy as np
import pytest
import torch

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

from envs import game_class  # noqa: E402
from envs.evaluate import Match  # noqa: E402
from envs.opponents import RandomOpponent  # noqa: E402
from envs.policy import CheckpointError, Policy, save_policy  # noqa: E402
from envs.scene import ACT_DIM, ACTION_BOUND  # noqa: E402
from envs.zoo import ZOO_DIR  # noqa: E402

_TZ = []


def load_tz():
    """train_zoo.py as a module (its training loop is under __main__)."""
    if not _TZ:
        spec = importlib.util.spec_from_file_location("_train_zoo_rel", os.path.join(ROOT, "train_zoo.py"))
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        _TZ.append(mod)
    return _TZ[0]


def run_tz(*args, timeout=180):
    return subprocess.run([sys.executable, "train_zoo.py", *args], cwd=ROOT, capture_output=True, text=True, timeout=timeout)


def zoo(env_id, name):
    return os.path.join(ZOO_DIR, env_id, name + ".pt")


def random_policy(env_id, seat, seed=0):
    """A policy with random weights and normaliser (not the near-zero init), as a checkpoint's would be."""
    game = game_class(env_id)
    torch.manual_seed(seed)
    policy = Policy(game.obs_dim, ACT_DIM[game.morphologies[seat]], (16,))
    with torch.no_grad():
        for p in policy.actor_mean.parameters():
            p.normal_(0.0, 0.5)
        policy.obs_mean.normal_(0.0, 1.0)
        policy.obs_var.uniform_(0.5, 2.0)
    return policy


def save(path, policy, env_id, seat):
    save_policy(
        str(path), policy, env_id=env_id, seat=f"agent{seat}", action_bound=ACTION_BOUND[game_class(env_id).morphologies[seat]]
    )
    return str(path)


def arena_state(run, steps=15):
    """Observations (N, 2, D) of the evaluator's arenas a few random steps after the start
    (off the seat-symmetric start, so that a mirroring error shows)."""
    rng = np.random.default_rng(0)
    obs = run.arenas.reset()
    for _ in range(steps):
        obs, *_ = run.arenas.step(*(rng.uniform(-0.5, 0.5, (run.n, d)) for d in run.arenas.act_dims))
    return obs


def train_zoo_actions(env_id, opponent, obs):
    """The opponents' actions in train_zoo's layout: learner in seat 0 in the first half of the
    arenas, seat 1 in the second, one opponent group per half (so the opponent takes seat 1, then 0)."""
    tz = load_tz()
    n = len(obs)
    seat = np.repeat([0, 1], n // 2)
    cache = {}
    opponents = [
        (g, *tz.group_opponent(opponent, env_id, 1 - seat[g[0]], 7, cache)) for g in (np.arange(n // 2), np.arange(n // 2, n))
    ]
    actions = [np.full((n, d), np.nan) for d in (ACT_DIM[m] for m in game_class(env_id).morphologies)]
    tz.opponent_actions(opponents, obs, seat, actions)
    return actions


def evaluator_actions(env_id, agent0, agent1):
    """The evaluator's agents' actions, as its play loop computes them, and the arena state."""
    run = Match(env_id, agent0, agent1, episodes=4, seed=0, num_arenas=4)
    obs = arena_state(run)
    return obs, [run.agents[s].act(obs[:, s].astype(np.float32)) for s in (0, 1)]


def assert_same_actions(got, want):
    """Equal to float32 rounding, not bit for bit: the trainer batches 2 rows per opponent group, the
    evaluator 4, and a BLAS may sum in another order for another batch size (measured: up to 2e-6 on
    an AMD EPYC); a wrong seat, frame or normaliser moves actions by far more."""
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-5)


def assert_same_as_evaluator(env_id, opponent, agent0, agent1):
    obs, want = evaluator_actions(env_id, agent0, agent1)
    got = train_zoo_actions(env_id, opponent, obs)
    assert_same_actions(got[1][:2], want[1][:2])  # opponent in seat agent1
    assert_same_actions(got[0][2:], want[0][2:])  # opponent in seat agent0
    assert np.isnan(got[0][:2]).all() and np.isnan(got[1][2:]).all()  # the learner's seats are left alone


# ---------------------------------------------------------------------------------------------
# 1. fixed opponents play each seat as the evaluator plays it


@pytest.mark.parametrize(
    "env_id, spec, agent0, agent1",
    [
        # zoo:1 is shipped for seat agent0 only: in seat agent1 it plays its checkpoint, mirrored
        ("SumoAnts-v0", "zoo:1", "zoo:1", zoo("SumoAnts-v0", "agent0_1")),
        ("RunToGoalAnts-v0", "zoo:1", "zoo:1", zoo("RunToGoalAnts-v0", "agent0_1")),
        # zoo:2 is shipped for seat agent1 (an agent0 checkpoint, mirrored there): in seat agent0 unmirrored
        ("RunToGoalAnts-v0", "zoo:2", zoo("RunToGoalAnts-v0", "agent1_2"), "zoo:2"),
        # a checkpoint path in both seats
        ("SumoAnts-v0", zoo("SumoAnts-v0", "agent0_1"), zoo("SumoAnts-v0", "agent0_1"), zoo("SumoAnts-v0", "agent0_1")),
    ],
)
def test_fixed_checkpoint_opponent_acts_as_the_evaluators_agent(env_id, spec, agent0, agent1):
    assert_same_as_evaluator(env_id, spec, agent0, agent1)


@pytest.mark.parametrize("env_id", ["SumoAnts-v0", "KickAndDefend-v0"])
def test_snapshot_opponent_acts_as_the_evaluators_agent(env_id, tmp_path):
    """A pool snapshot is the learner's policy: agent0's frame in a symmetric game (mirrored in seat
    agent1); in an asymmetric game the other role's, in its own seat."""
    if env_id == "SumoAnts-v0":
        policy = random_policy(env_id, 0)
        path = save(tmp_path / "snap.pt", policy, env_id, 0)
        assert_same_as_evaluator(env_id, policy, path, path)
    else:  # the keeper's snapshot plays the keeper (agent1) against the kicker learner, and vice versa
        keeper, kicker = random_policy(env_id, 1, seed=1), random_policy(env_id, 0, seed=2)
        obs, want = evaluator_actions(
            env_id, save(tmp_path / "k0.pt", kicker, env_id, 0), save(tmp_path / "k1.pt", keeper, env_id, 1)
        )
        tz, seat, cache = load_tz(), np.repeat([0, 1], 2), {}
        opponents = [
            (np.arange(2), *tz.group_opponent(keeper, env_id, 1, 0, cache)),
            (np.arange(2, 4), *tz.group_opponent(kicker, env_id, 0, 0, cache)),
        ]
        got = [np.full((4, 17), np.nan), np.full((4, 17), np.nan)]
        tz.opponent_actions(opponents, obs, seat, got)
        assert_same_actions(got[1][:2], want[1][:2])
        assert_same_actions(got[0][2:], want[0][2:])


def test_asymmetric_checkpoint_plays_only_its_own_seat(tmp_path):
    """KickAndDefend: a keeper (agent1) checkpoint plays the keeper as the evaluator does; placed in
    the kicker's seat it is refused (it used to play the kicker silently)."""
    env_id = "KickAndDefend-v0"
    keeper = save(tmp_path / "keeper.pt", random_policy(env_id, 1), env_id, 1)
    tz = load_tz()
    obs, want = evaluator_actions(env_id, "zero", keeper)
    opp, _ = tz.group_opponent(keeper, env_id, 1, 0, {})
    got = [np.zeros((4, 17)), np.full((4, 17), np.nan)]
    tz.opponent_actions([(np.arange(4), opp, "PolicyOpponent")], obs, np.zeros(4, dtype=int), got)
    np.testing.assert_array_equal(got[1], want[1])
    with pytest.raises(CheckpointError, match="made for seat 'agent1', but it is placed in seat 'agent0'"):
        tz.group_opponent(keeper, env_id, 0, 0, {})


def test_fixed_opponents_are_built_once_per_spec_and_seat_and_seeded(monkeypatch):
    tz = load_tz()
    built = []
    make = tz.make_opponent
    monkeypatch.setattr(tz, "make_opponent", lambda *a, **k: built.append(a[:3]) or make(*a, **k))
    cache = {}
    for _ in range(5):
        for s in (0, 1):
            tz.group_opponent("zoo:1", "SumoAnts-v0", s, 3, cache)
            tz.group_opponent("random", "SumoAnts-v0", s, 3, cache)
    assert len(built) == 4 and len(cache) == 4
    # each draw is a copy reseeded with its seed: the stream a new RandomOpponent(seed) gives,
    # independent of another group's draw of the same spec
    obs = np.zeros((3, game_class("SumoAnts-v0").obs_dim), dtype=np.float32)
    a, _ = tz.group_opponent("random", "SumoAnts-v0", 1, 11, cache)
    b, _ = tz.group_opponent("random", "SumoAnts-v0", 1, 12, cache)
    np.testing.assert_array_equal(a.act(obs), RandomOpponent(8, 1.0, 11).act(obs))
    np.testing.assert_array_equal(b.act(obs), RandomOpponent(8, 1.0, 12).act(obs))


# ---------------------------------------------------------------------------------------------
# 2, 3. bad sizes, counts and specs: one-line errors at start-up, no run folder

SMALL = ["--total-timesteps", "256", "--num-envs", "2", "--num-steps", "128", "--update-epochs", "1"]


def assert_refused(p, run_dir, *needles):
    assert p.returncode != 0, p.stdout[-2000:]
    assert "Traceback" not in p.stderr, p.stderr[-3000:]
    last = p.stderr.strip().splitlines()[-1]
    assert last.startswith("error: "), p.stderr[-3000:]
    for s in needles:
        assert s in last, (s, last)
    assert "iter " not in p.stdout  # nothing was trained
    assert not os.path.exists(run_dir)


BAD = [
    (["--num-minibatches", "0"], ["--num-minibatches"]),
    (["--update-epochs", "0"], ["--update-epochs"]),
    (["--save-every", "0"], ["--save-every"]),
    (["--snapshot-every", "0"], ["--snapshot-every"]),
    (["--recent-frac", "0"], ["--recent-frac"]),
    (["--recent-frac", "1.5"], ["--recent-frac"]),
    (["--pool-size", "0"], ["--pool-size"]),
    (["--opponent-groups", "0"], ["--opponent-groups"]),
    (["--fixed-opponent-prob", "-0.1"], ["--fixed-opponent-prob"]),
    (["--fixed-opponent-prob", "1.5"], ["--fixed-opponent-prob"]),
    (["--env-id", "NoSuchGame-v0"], ["--env-id", "NoSuchGame-v0", "SumoAnts-v0", "KickAndDefend-v0"]),
    # a minibatch of one sample (129 = 4 x 32 + 1) turned every weight into NaN
    (
        ["--env-id", "KickAndDefend-v0", "--total-timesteps", "258", "--num-envs", "2", "--num-steps", "129"],
        ["--num-minibatches 4", "129"],
    ),
    (["--fixed-opponents", "random", "zoo:99"], ["--fixed-opponents", "zoo:99"]),
]


@pytest.mark.parametrize("args, needles", BAD, ids=[" ".join(a) for a, _ in BAD])
def test_bad_sizes_and_counts_are_refused_at_start_up(tmp_path, args, needles):
    run_dir = tmp_path / "run"
    p = run_tz(*SMALL, *args, "--run-dir", str(run_dir))
    assert_refused(p, run_dir, *needles)


@pytest.mark.parametrize("case", ["other game", "wrong seat", "not a checkpoint"])
def test_bad_fixed_opponent_checkpoints_are_refused_at_start_up(tmp_path, case):
    if case == "other game":
        env_id, ckpt, needle = "RunToGoalAnts-v0", zoo("SumoAnts-v0", "agent0_1"), "SumoAnts-v0"
    elif case == "wrong seat":  # a keeper would play both seats, the kicker's too
        env_id, needle = "KickAndDefend-v0", "agent0"
        ckpt = save(tmp_path / "keeper.pt", random_policy(env_id, 1), env_id, 1)
    else:
        env_id, ckpt, needle = "SumoAnts-v0", str(tmp_path / "junk.pt"), "junk.pt"
        (tmp_path / "junk.pt").write_bytes(b"not a checkpoint\n")
    run_dir = tmp_path / "run"
    p = run_tz(*SMALL, "--env-id", env_id, "--fixed-opponents", "random", ckpt, "--run-dir", str(run_dir))
    assert_refused(p, run_dir, "--fixed-opponents", ckpt, needle)
