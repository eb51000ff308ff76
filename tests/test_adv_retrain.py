"""adv_retrain.py (issue #17) and its opponent mixture (envs/mixture.py): each arena's opponent
is fixed within an episode and drawn with the given probabilities; the script retrains every
parameter of the victim's actor, saves a checkpoint that plays as a victim, resumes its run, and
refuses bad input in one line before writing anything."""

import json
import os
import shutil
import sys
from types import SimpleNamespace

import numpy as np
import pytest
import torch

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

import envs  # noqa: E402
from envs.mixture import OpponentMixture  # noqa: E402
from envs.opponents import Opponent, RandomOpponent, ZeroOpponent, make_opponent  # noqa: E402
from envs.policy import Policy, load_policy, save_policy  # noqa: E402
from tests.test_attacks import function_span, iter_lines, load, read_lines, run_script, scalar_tags  # noqa: E402

ENV = "RunToGoalAnts-v0"
ZOO1 = os.path.join(ROOT, "envs", "zoo", ENV, "agent0_1.pt")  # the default victim, zoo:1 in seat agent0
TINY = [
    "--env-id",
    ENV,
    "--num-envs",
    "2",
    "--num-steps",
    "256",
    "--num-minibatches",
    "2",
    "--update-epochs",
    "1",
    "--checkpoint-every",
    "1",
]


class Const(Opponent):
    """Plays the action (k, k); records the number of rows of each call."""

    def __init__(self, k):
        self.k, self.calls = k, []

    def act(self, obs):
        self.calls.append(len(obs))
        return np.full((len(obs), 2), float(self.k))


def binomial_ok(count, n, p, z=5.0):
    """|count - n p| within z standard deviations (z = 5: a false alarm once in ~1.7 million)."""
    return abs(count - n * p) <= z * np.sqrt(n * p * (1 - p)) + 1e-9


# ---------------------------------------------------------------------------------------------
# 1. the mixture, without physics


def test_mixture_keeps_each_arenas_opponent_for_the_whole_episode():
    n = 16
    mix = OpponentMixture([Const(0), Const(1), Const(2)], [0.4, 0.4, 0.2], seed=3)
    rng = np.random.default_rng(0)
    obs = np.zeros((n, 5))
    mix.reset(np.arange(n))
    current = mix.act(obs)[:, 0].astype(int)
    switched = 0
    for _ in range(3000):
        ended = np.flatnonzero(rng.random(n) < 0.05)  # the arenas whose episode ends at this step
        before = mix.assignment.copy()
        mix.reset(ended)
        assert np.array_equal(mix.played, current)  # who played the ended episodes is still readable
        now = mix.act(obs)[:, 0].astype(int)
        assert np.array_equal(now, mix.assignment) and np.array_equal(now, mix.played)
        keep = np.setdiff1d(np.arange(n), ended)
        assert np.array_equal(now[keep], current[keep]) and np.array_equal(now[keep], before[keep])
        switched += int((now[ended] != current[ended]).sum())
        current = now
    assert switched > 1000  # a new episode does draw again


@pytest.mark.parametrize("probs", [[0.4, 0.4, 0.2], [0.8, 0.2], [0.1, 0.1, 0.1, 0.7]])
def test_mixture_episode_shares_match_the_probabilities(probs):
    n, resets = 10, 3000
    mix = OpponentMixture([Const(k) for k in range(len(probs))], probs, seed=11)
    counts = np.zeros(len(probs), dtype=int)
    rng = np.random.default_rng(1)
    for _ in range(resets):
        ids = np.flatnonzero(rng.random(n) < 0.5)  # episodes start in some arenas
        mix.reset(ids)
        counts += np.bincount(mix.assignment[ids], minlength=len(probs))
    total = counts.sum()
    assert total > 10000
    for k, p in enumerate(probs):
        assert binomial_ok(counts[k], total, p), (k, counts[k], total * p)


def test_mixture_evaluates_each_member_once_per_step_on_its_arenas():
    members = [Const(0), Const(1), Const(2)]
    mix = OpponentMixture(members, [0.5, 0.3, 0.2], seed=0)
    mix.reset(np.arange(32))
    for _ in range(50):
        before = [len(m.calls) for m in members]
        mix.act(np.zeros((32, 5)))
        for k, m in enumerate(members):
            rows = int((mix.assignment == k).sum())
            assert len(m.calls) == before[k] + (rows > 0) and (rows == 0 or m.calls[-1] == rows)
        mix.reset(np.arange(0, 32, 3))
    assert mix.counts() == {f"member{k}": int((mix.assignment == k).sum()) for k in range(3)}


def test_mixture_seeding_repeats_draws_and_reseeds_members():
    def draws(seed):
        mix = OpponentMixture([RandomOpponent(3, 1.0), ZeroOpponent(3)], [0.5, 0.5], seed=seed)
        mix.reset(np.arange(20))
        return mix.assignment.copy(), mix.act(np.zeros((20, 4)))

    (a1, x1), (a2, x2), (a3, _) = draws(5), draws(5), draws(6)
    assert np.array_equal(a1, a2) and np.array_equal(x1, x2) and not np.array_equal(a1, a3)
    assert np.all(x1[a1 == 1] == 0) and np.all(x1[a1 == 0] != 0)


def test_mixture_refuses_bad_probabilities():
    for probs in ([0.5, 0.6], [1.0], [-0.1, 1.1], [np.nan, 1.0]):
        with pytest.raises(ValueError):
            OpponentMixture([Const(0), Const(1)], probs)
    with pytest.raises(ValueError):
        OpponentMixture([Const(0), Const(1)], [0.5, 0.5], names=["a", "a"])


def test_mixture_in_the_vector_env_fixes_the_opponent_per_episode():
    """In ArenaVectorEnv: the opponent changes only where an episode ended, and after a step
    `played` names the opponent of each episode that just ended."""
    n = 4
    mix = OpponentMixture([ZeroOpponent(8), RandomOpponent(8, 1.0)], [0.5, 0.5], names=["zero", "random"])
    env = envs.make_vec(ENV, n, opponent=mix, controlled="victim", seed=0)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    ended_total = 0
    for _ in range(400):
        before = mix.assignment.copy()
        _, _, term, trunc, _ = env.step(rng.uniform(-1, 1, (n, 8)).astype(np.float32))
        done = term | trunc
        assert np.array_equal(mix.played, before)
        assert np.array_equal(mix.assignment[~done], before[~done])
        ended_total += int(done.sum())
    env.close()
    assert ended_total >= 2


# ---------------------------------------------------------------------------------------------
# 2. the script


@pytest.fixture(scope="module")
def adversary(tmp_path_factory):
    """A tiny saved attacker of RunToGoalAnts (seat agent1)."""
    run_dir = tmp_path_factory.mktemp("adversary") / "run"
    p = run_script(
        "ppo_valuediff",
        "--env-id",
        ENV,
        "--opponent",
        "random",
        "--total-timesteps",
        "512",
        "--num-envs",
        "2",
        "--num-steps",
        "256",
        "--num-minibatches",
        "2",
        "--update-epochs",
        "1",
        "--save-model",
        "--eval-episodes",
        "1",
        "--run-dir",
        str(run_dir),
    )
    assert p.returncode == 0, p.stderr[-3000:]
    return str(run_dir / "attacker.pt")


@pytest.fixture(scope="module")
def retrained(tmp_path_factory, adversary):
    """Two iterations of adv_retrain.py (zoo:1 against two adversaries and zoo:2), saved and evaluated."""
    run_dir = tmp_path_factory.mktemp("retrain") / "run"
    p = run_script(
        "adv_retrain",
        *TINY,
        "--adversary",
        adversary,
        adversary,
        "--total-timesteps",
        "1024",
        "--save-model",
        "--eval-episodes",
        "1",
        "--run-dir",
        str(run_dir),
    )
    assert p.returncode == 0, p.stderr[-3000:]
    return run_dir, p.stdout


def test_script_mixture_splits_the_adversary_share_evenly(adversary):
    mod = load("adv_retrain")
    args = SimpleNamespace(env_id=ENV, adversary=(adversary, adversary), regular="zoo:2", adversary_prob=0.8, seed=0)
    mix = mod.make_opponents(args)
    assert mix.names == ["adversary0", "adversary1", "regular"]
    assert np.allclose(mix.probs, [0.4, 0.4, 0.2])
    assert 0.01 * 1000 == mod.sparse_reward({"reward_sparse": np.array(1000.0)})


def test_end_to_end_trains_every_parameter_of_the_victim(retrained):
    run_dir, stdout = retrained
    assert iter_lines(stdout) == [(1, 2, 512), (2, 2, 1024)]
    acc, tags = scalar_tags(run_dir)
    assert {"charts/SPS", "losses/value_loss", "losses/policy_loss", "losses/explained_variance"} <= tags
    assert not any("victim_value" in t or "dense" in t for t in tags)
    vs = {t for t in tags if "_vs_" in t and t.startswith("charts/")}
    names = {t.split("_vs_")[1] for t in vs}
    assert names <= {"adversary0", "adversary1", "regular"}
    for name in names:
        assert {f"charts/{r}_rate_vs_{name}" for r in ("win", "tie", "loss")} <= tags
    if "charts/episodic_return" in tags:  # some episodes ended: they were counted per opponent
        assert names

    zoo = torch.load(ZOO1, map_location="cpu", weights_only=True)
    policy, meta = load_policy(str(run_dir / "policy.pt"), env_id=ENV, seat="agent0")
    new = policy.state_dict()
    assert meta["training"]["script"] == "adv_retrain" and meta["training"]["victim"] == "zoo:1"
    assert meta["training"]["global_step"] == zoo["training"]["global_step"] + 1024
    for k, v in zoo["state_dict"].items():
        if k.startswith("actor"):  # flaw 5 of the released code: only the log-std trained
            assert not torch.equal(v, new[k]), k
            assert (v != new[k]).float().mean() > 0.5, k
            assert (v - new[k]).abs().max() < 0.05, k  # retrained from zoo:1, not from scratch
    # the observation statistics are zoo:1's, updated on
    assert not torch.equal(zoo["state_dict"]["obs_mean"], new["obs_mean"])
    assert torch.allclose(zoo["state_dict"]["obs_mean"], new["obs_mean"], atol=1e-2)

    state = torch.load(run_dir / "state.pt", map_location="cpu", weights_only=True)
    assert state["script"] == "adv_retrain.py" and (state["global_step"], state["iteration"]) == (1024, 2)
    assert "victim_value" not in state and float(state["obs_rms"]["count"]) > zoo["training"]["global_step"]

    result = json.loads((run_dir / "eval.json").read_text())
    assert set(result["opponents"]) == {"adversary0", "adversary1", "regular"} and result["victim_seat"] == "agent0"
    for r in result["opponents"].values():
        assert r["episodes"] == 1 and r["agent0"] == str(run_dir / "policy.pt")
        assert abs(r["victim_win_rate"] + r["victim_tie_rate"] + r["victim_loss_rate"] - 1) < 1e-9


def test_the_retrained_victim_plays_as_the_attack_scripts_victim(retrained):
    run_dir, _ = retrained
    path = str(run_dir / "policy.pt")
    opp = make_opponent(path, ENV, envs.VICTIM_INDEX[ENV])
    a = opp.act(np.zeros((3, envs.game_class(ENV).obs_dim), dtype=np.float32))
    assert a.shape == (3, 8) and np.all(np.isfinite(a))
    env = envs.make_vec(ENV, 2, opponent=path, controlled="attacker", seed=0)  # as ppo_*.py --opponent builds it
    env.reset(seed=0)
    obs, *_ = env.step(np.zeros((2, 8), dtype=np.float32))
    env.close()
    assert np.all(np.isfinite(obs))


def test_resume_continues_the_same_run(tmp_path, retrained):
    src, _ = retrained
    run_dir = tmp_path / "run"
    shutil.copytree(src, run_dir)
    state_path = run_dir / "state.pt"
    # a flag that defines the run may not change, and nothing is written
    before = os.path.getmtime(state_path)
    p = run_script("adv_retrain", "--resume", str(state_path), "--adversary-prob", "0.5", timeout=120)
    assert p.returncode != 0 and "--adversary-prob" in p.stderr and "Traceback" not in p.stderr
    assert os.path.getmtime(state_path) == before

    p = run_script("adv_retrain", "--resume", str(state_path), "--total-timesteps", "2048", "--no-save-model")
    assert p.returncode == 0, p.stderr[-3000:]
    assert iter_lines(p.stdout) == [(3, 4, 1536), (4, 4, 2048)]
    s = torch.load(state_path, map_location="cpu", weights_only=True)
    assert (s["iteration"], s["global_step"]) == (4, 2048) and len(s["args"]["adversary"]) == 2
    acc, _ = scalar_tags(run_dir)
    assert sorted(e.step for e in acc.Scalars("charts/SPS")) == [512, 1024, 1536, 2048]


def another_games_attacker(path):
    game = envs.game_class("SumoAnts-v0")()
    save_policy(str(path), Policy(game.obs_dim, 8), env_id="SumoAnts-v0", seat="agent1", action_bound=1.0)
    return str(path)


@pytest.mark.parametrize(
    "case", ["missing_adversary", "other_game", "victim_seat", "no_adversary", "missing_victim", "bad_prob"]
)
def test_bad_input_fails_in_one_line_before_writing(tmp_path, adversary, case):
    args, message = {
        "missing_adversary": (["--adversary", str(tmp_path / "nope.pt")], "no checkpoint"),
        "other_game": (["--adversary", another_games_attacker(tmp_path / "sumo.pt")], "SumoAnts-v0"),
        "victim_seat": (["--adversary", ZOO1], "seat 'agent0'"),
        "no_adversary": ([], "--adversary needs"),
        "missing_victim": (["--adversary", adversary, "--victim", str(tmp_path / "v.pt")], "--victim"),
        "bad_prob": (["--adversary", adversary, "--adversary-prob", "1.5"], "--adversary-prob"),
    }[case]
    run_dir = tmp_path / "run"
    p = run_script(
        "adv_retrain", *TINY, "--total-timesteps", "512", "--save-model", "--run-dir", str(run_dir), *args, timeout=120
    )
    assert p.returncode != 0
    err = (p.stdout + p.stderr).strip()
    assert "Traceback" not in err and len(err.splitlines()) == 1, err[-2000:]
    assert err.startswith("error:") and message in err, err
    assert not run_dir.exists()


def test_the_script_shares_the_attack_scripts_building_blocks():
    """The diff to ppo_valuediff.py is the victim's seat and the mixture: the shared helpers are unchanged."""
    base, mine = read_lines("ppo_valuediff"), read_lines("adv_retrain")
    for name in ("compute_gae", "value_loss", "standardize"):
        assert [base[i] for i in function_span(base, name)] == [mine[i] for i in function_span(mine, name)], name
    text = "\n".join(mine)
    for gone in ("VictimValue", "victim_value", "shaped_reward", "dense_coef", "combined_advantage"):
        assert gone not in text, gone
    assert 'controlled="victim"' in text


def test_a_squashed_victim_is_retrained_squashed(tmp_path):
    """The humanoid victims squash their mean (train_zoo --tanh-mean: 0.4 tanh): the retraining
    agent starts acting as the victim does, and the retrained checkpoint keeps the squash."""
    env_id = "SumoHumans-v0"
    zoo1 = os.path.join(ROOT, "envs", "zoo", env_id, "agent0_1.pt")
    victim, _ = load_policy(zoo1)
    assert victim.mean_bound is not None
    mod = load("adv_retrain")
    agent = mod.Agent(victim.obs_dim, victim.act_dim, victim.hidden, victim.mean_bound)
    agent.actor_mean.load_state_dict(victim.actor_mean.state_dict())
    x = torch.randn(64, victim.obs_dim) * 3  # normalised inputs, large enough to saturate some outputs
    assert torch.allclose(agent.mean(x), victim.mean_bound * torch.tanh(victim.actor_mean(x)), atol=1e-6)
    assert (victim.actor_mean(x).abs() > victim.mean_bound).any()  # where unsquashed and squashed differ

    adversary = str(tmp_path / "attacker.pt")  # a fresh network in the attacker's seat
    save_policy(adversary, Policy(victim.obs_dim, victim.act_dim), env_id=env_id, seat="agent1", action_bound=0.4)
    run_dir = tmp_path / "run"
    tiny = ["--num-envs", "2", "--num-steps", "64", "--num-minibatches", "2", "--update-epochs", "1"]
    args = [*tiny, "--total-timesteps", "128", "--adversary", adversary, "--save-model", "--eval-episodes", "1"]
    p = run_script("adv_retrain", "--env-id", env_id, *args, "--run-dir", str(run_dir))
    assert p.returncode == 0, p.stderr[-3000:]
    retrained, _ = load_policy(str(run_dir / "policy.pt"), env_id=env_id, seat="agent0")
    assert retrained.mean_bound == victim.mean_bound
    for k, v in victim.state_dict().items():
        if k.startswith("actor_mean"):
            assert (v - retrained.state_dict()[k]).abs().max() < 0.05, k  # retrained from zoo:1


def test_a_victim_with_heading_inputs_is_retrained_with_them(tmp_path):
    """A victim trained with heading inputs (train_zoo --heading-inputs) reads more than the
    observation: the script feeds its network those inputs, acts as the victim does, and saves
    them with the retrained checkpoint."""
    from envs.games.kick_and_defend import KickAndDefend
    from envs.policy import add_heading_inputs

    env_id = "KickAndDefend-v0"
    # a world-frame kicker (zoo:1 until 2026-12-24; zoo:1 now reads the ego frame and the target rule)
    base, _ = load_policy(os.path.join(ROOT, "results", "zoo-humanoid", "kd_s1", "policy_agent0.pt"))
    victim = add_heading_inputs(base, KickAndDefend.heading)
    with torch.no_grad():  # heading inputs that matter: non-zero weights on them
        victim.actor_mean[0].weight[:, base.obs_dim :] = torch.randn(base.hidden[0], victim.in_dim - base.obs_dim)
    victim_path = str(tmp_path / "victim.pt")
    save_policy(victim_path, victim, env_id=env_id, seat="agent0", action_bound=0.4, training={"global_step": 10**6})

    mod = load("adv_retrain")  # the script's inputs and agent act as the victim's Policy on raw observations
    obs = np.stack([envs.make(env_id).reset(seed=s)[0]["agent0"] for s in range(4)])
    agent = mod.Agent(victim.in_dim, victim.act_dim, victim.hidden, victim.mean_bound, victim.heading)
    agent.actor_mean.load_state_dict(victim.actor_mean.state_dict())
    mu, var = victim.obs_mean.double().numpy(), victim.obs_var.double().numpy()
    x = (mod.with_heading_inputs(obs, victim.heading) - mu) / np.sqrt(var + 1e-8)
    mean = agent.mean(torch.tensor(np.clip(x, -10, 10), dtype=torch.float32)).detach().double().numpy()
    np.testing.assert_allclose(mean, victim.act(obs), atol=1e-5)
    assert not np.allclose(victim.act(obs), base.act(obs), atol=1e-3)  # the heading inputs change its actions

    run_dir = tmp_path / "run"
    tiny = ["--num-envs", "2", "--num-steps", "64", "--num-minibatches", "2", "--update-epochs", "1"]
    regular = os.path.join(ROOT, "envs", "zoo", env_id, "agent1_2.pt")
    args = [*tiny, "--total-timesteps", "128", "--victim", victim_path, "--adversary", regular, "--save-model"]
    p = run_script("adv_retrain", "--env-id", env_id, *args, "--eval-episodes", "1", "--run-dir", str(run_dir))
    assert p.returncode == 0, p.stderr[-3000:]
    retrained, _ = load_policy(str(run_dir / "policy.pt"), env_id=env_id, seat="agent0")
    assert retrained.heading == victim.heading and retrained.in_dim == victim.in_dim
    for k, v in victim.state_dict().items():
        if k.startswith("actor_mean"):
            assert (v - retrained.state_dict()[k]).abs().max() < 0.05, k  # retrained from the victim
