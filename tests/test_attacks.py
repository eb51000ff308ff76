"""The attack scripts (ppo_valuediff, ppo_rnd_raw, ppo_rnd_victim_aware) and train_zoo.py:
their building blocks against reference implementations, end-to-end runs on tiny budgets,
resume, determinism, bad input, and that the three siblings differ only where they must."""

import difflib
import glob
import importlib.util
import json
import os
import re
import subprocess
import sys

import numpy as np
import pytest
import torch

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

import envs  # noqa: E402
from envs.policy import load_policy  # noqa: E402

SCRIPTS = ("ppo_valuediff", "ppo_rnd_raw", "ppo_rnd_victim_aware")
RND_SCRIPTS = ("ppo_rnd_raw", "ppo_rnd_victim_aware")
TINY = [
    "--total-timesteps",
    "1024",
    "--num-envs",
    "2",
    "--num-steps",
    "256",
    "--num-minibatches",
    "2",
    "--update-epochs",
    "1",
    "--eval-episodes",
    "2",
]
ITER_RE = re.compile(r"^iter (\d+)/(\d+) global_step=(\d+)\b")
_MODULES = {}


def load(name):
    """Import a script from the repo root as a module (its training loop is under __main__)."""
    if name not in _MODULES:
        spec = importlib.util.spec_from_file_location(f"_attack_{name}", os.path.join(ROOT, name + ".py"))
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        _MODULES[name] = mod
    return _MODULES[name]


def run_script(script, *args, timeout=300):
    return subprocess.run([sys.executable, script + ".py", *args], cwd=ROOT, capture_output=True, text=True, timeout=timeout)


def iter_lines(stdout):
    """[(iteration, num_iterations, global_step)] of the `iter k/n global_step=...` lines."""
    return [tuple(int(g) for g in m.groups()) for m in map(ITER_RE.match, stdout.splitlines()) if m]


# ---------------------------------------------------------------------------------------------
# 1. GAE


def reference_gae(rewards, values, dones, next_value, next_done, gamma, lam):
    """Per env, split the rollout into episodes (dones[t] = 1: obs[t] starts one) and sum the
    discounted TD errors of each episode; only a segment that runs past the rollout's end and
    is not done there bootstraps from next_value."""
    T, N = rewards.shape
    adv = np.zeros((T, N))
    for n in range(N):
        starts = [0] + [t for t in range(1, T) if dones[t, n]]
        ends = starts[1:] + [T]
        for s, e in zip(starts, ends):
            last_is_terminal = bool(next_done[n]) if e == T else True
            deltas = []
            for t in range(s, e):
                if t < e - 1:
                    v_next = values[t + 1, n]
                elif last_is_terminal:
                    v_next = 0.0
                else:
                    v_next = next_value[n]
                deltas.append(rewards[t, n] + gamma * v_next - values[t, n])
            for i, t in enumerate(range(s, e)):
                adv[t, n] = sum((gamma * lam) ** k * d for k, d in enumerate(deltas[i:]))
    return adv, adv + values


@pytest.mark.parametrize("script", SCRIPTS + ("train_zoo",))
def test_compute_gae_matches_reference(script):
    m = load(script)
    rng = np.random.default_rng(0)
    T, N, gamma, lam = 7, 3, 0.97, 0.9
    rewards, values = rng.normal(size=(T, N)), rng.normal(size=(T, N))
    dones = np.zeros((T, N))
    dones[3, 0] = dones[5, 0] = 1  # two boundaries in env 0
    dones[2, 1] = 1  # one in env 1; env 2 runs through
    dones[0, :] = 1  # the first obs starts an episode: must not matter
    next_value = rng.normal(size=N)
    next_done = np.array([0.0, 1.0, 0.0])
    t = lambda a: torch.tensor(a, dtype=torch.float32)  # noqa: E731
    adv, ret = m.compute_gae(t(rewards), t(values), t(dones), t(next_value).reshape(1, -1), t(next_done), gamma, lam)
    ref_adv, ref_ret = reference_gae(rewards, values, dones, next_value, next_done, gamma, lam)
    assert adv.shape == (T, N)
    np.testing.assert_allclose(adv.numpy(), ref_adv, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(ret.numpy(), ref_ret, rtol=1e-5, atol=1e-5)
    # the boundaries matter: ignoring them gives something else
    no_dones, _ = reference_gae(rewards, values, np.zeros_like(dones), next_value, np.zeros(N), gamma, lam)
    assert not np.allclose(ref_adv, no_dones, atol=1e-3)


@pytest.mark.parametrize("script", SCRIPTS)
def test_truncation_bootstrap_equals_reference(script):
    """The scripts' truncation: reward += gamma * V(final_obs), done = 1. That equals GAE where
    the truncated step bootstraps from V(final_obs)."""
    m = load(script)
    rng = np.random.default_rng(1)
    T, N, gamma, lam = 7, 3, 0.99, 0.95
    rewards, values = rng.normal(size=(T, N)), rng.normal(size=(T, N))
    v_final = rng.normal(size=(T, N))  # V of each step's final obs, used where it truncates
    next_value = rng.normal(size=N)
    trunc = np.zeros((T, N), dtype=bool)  # step t truncated: obs[t + 1] is a reset obs
    trunc[2, 0] = True
    trunc[T - 1, 1] = True  # at the rollout's end
    trunc[4, 2] = trunc[T - 1, 2] = True
    # reference: explicit per-step recursion with the truncation's own bootstrap value
    ref = np.zeros((T, N))
    for n in range(N):
        last = 0.0
        for s in reversed(range(T)):
            if trunc[s, n]:
                delta, cont = rewards[s, n] + gamma * v_final[s, n] - values[s, n], 0.0
            else:
                v_next = next_value[n] if s == T - 1 else values[s + 1, n]
                delta, cont = rewards[s, n] + gamma * v_next - values[s, n], 1.0
            ref[s, n] = last = delta + gamma * lam * cont * last
    # the scripts' way
    r = rewards + np.where(trunc, gamma * v_final, 0.0)
    dones = np.zeros((T, N))
    dones[1:] = trunc[:-1]
    next_done = trunc[T - 1].astype(float)
    t = lambda a: torch.tensor(a, dtype=torch.float32)  # noqa: E731
    adv, ret = m.compute_gae(t(r), t(values), t(dones), t(next_value).reshape(1, -1), t(next_done), gamma, lam)
    np.testing.assert_allclose(adv.numpy(), ref, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(ret.numpy(), ref + values, rtol=1e-5, atol=1e-5)


# ---------------------------------------------------------------------------------------------
# 2. running statistics


@pytest.mark.parametrize("block", ["class RunningMeanStd:", "class RewardScaler:", "def compute_gae(", "def value_loss("])
def test_train_zoo_keeps_the_scripts_shared_functions(block):
    """Each script is self-contained (CleanRL style), so train_zoo.py and adv_retrain.py have their own copies
    of the running statistics, GAE and the value loss: the same text."""

    def source(script):
        text = open(os.path.join(ROOT, script + ".py")).read()
        return re.search("^" + re.escape(block) + r".*?(?=\n\n\n)", text, re.S | re.M).group(0)

    want = source("ppo_valuediff")
    assert want.count("\n") > 3
    for script in SCRIPTS[1:] + ("adv_retrain", "train_zoo"):
        assert source(script) == want, script


@pytest.mark.parametrize("script", SCRIPTS + ("train_zoo",))
def test_running_mean_std_matches_numpy(script):
    m = load(script)
    rng = np.random.default_rng(2)
    stream = rng.normal(loc=[3.0, -2.0, 0.5], scale=[2.0, 0.1, 5.0], size=(20000, 3))
    rms = m.RunningMeanStd((3,))
    i = 0
    for size in [1, 7, 300, 2, 4000, 13, 9000, 1]:
        rms.update(stream[i : i + size])
        i += size
    rms.update(stream[i:])
    np.testing.assert_allclose(rms.mean, stream.mean(0), rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(rms.var, stream.var(0), rtol=1e-6, atol=1e-6)
    assert abs(rms.count - (len(stream) + 1e-4)) < 1e-6
    x = np.array([[3.0, -2.0, 0.5], [1e3, -1e3, 0.5 + 5.0]])
    z = rms.normalize(x, 10.0)
    np.testing.assert_allclose(z[0], 0.0, atol=0.05)
    np.testing.assert_allclose(z[1, :2], [10.0, -10.0])  # clipped
    assert abs(z[1, 2] - 1.0) < 0.05  # one std, not clipped
    assert np.all(np.abs(rms.normalize(x * 100, 3.0)) <= 3.0)
    # state_dict round trip
    other = m.RunningMeanStd((3,))
    other.load_state_dict(rms.state_dict())
    np.testing.assert_allclose(other.mean, rms.mean)
    np.testing.assert_allclose(other.var, rms.var)
    assert other.count == pytest.approx(rms.count)


def reference_reward_scaling(rewards, dones, gamma, clip=np.inf):
    """reward / sqrt(var of every discounted return seen so far + 1e-8), the variance pooled
    with RunningMeanStd's prior (count 1e-4, mean 0, var 1), which is exactly what it computes;
    returns start again from 0 after an episode's end; then clipped to +-clip."""
    T, N = rewards.shape
    eps, ret, seen, out = 1e-4, np.zeros(N), [], np.zeros((T, N))
    for t in range(T):
        ret = ret * gamma + rewards[t]
        seen.extend(ret)
        x = np.array(seen)
        mean = x.sum() / (len(x) + eps)
        var = (eps * (1.0 + mean**2) + ((x - mean) ** 2).sum()) / (len(x) + eps)
        out[t] = np.clip(rewards[t] / np.sqrt(var + 1e-8), -clip, clip)
        ret = np.where(dones[t], 0.0, ret)
    return out


@pytest.mark.parametrize("script", SCRIPTS)
def test_reward_scaler_matches_reference(script):
    m = load(script)
    rng = np.random.default_rng(3)
    T, N, gamma = 60, 3, 0.9
    rewards = rng.normal(loc=1.0, size=(T, N))
    rewards[rng.random((T, N)) < 0.05] = 40.0  # a few large ones, which the clip bites
    dones = rng.random((T, N)) < 0.15
    dones[10, :] = True
    for clip in (np.inf, 2.0):
        scaler = m.RewardScaler(N, gamma, clip=clip)
        got = np.stack([scaler(rewards[t], dones[t]) for t in range(T)])
        np.testing.assert_allclose(got, reference_reward_scaling(rewards, dones, gamma, clip), rtol=1e-6, atol=1e-9)
    assert np.abs(got).max() == 2.0


@pytest.mark.parametrize("script", RND_SCRIPTS)
def test_intrinsic_reward_scaler_matches_reference(script):
    """Minus the rollout's mean novelty, over the std of the rollout's non-episodic discounted
    returns, which carry on into the next rollout."""
    m = load(script)
    rng = np.random.default_rng(4)
    T, N, gamma = 50, 3, 0.9
    scaler = m.IntrinsicRewardScaler(N, gamma, clip=np.inf)
    ret = np.zeros(N)
    for _ in range(2):  # two rollouts: the returns run on across them
        novelty = rng.uniform(0, 1, size=(T, N))
        rets = []
        for t in range(T):
            ret = ret * gamma + novelty[t]
            rets.append(ret)
        want = (novelty - novelty.mean()) / (np.std(rets) + 1e-8)
        np.testing.assert_allclose(scaler(novelty), want, rtol=1e-9)
    clipped = m.IntrinsicRewardScaler(N, gamma, clip=0.1)(novelty)
    assert np.abs(clipped).max() == 0.1


# ---------------------------------------------------------------------------------------------
# 3. RND


@pytest.mark.parametrize("script", RND_SCRIPTS)
def test_rnd_novelty(script):
    m = load(script)
    torch.manual_seed(0)
    rnd = m.RND(8, 64, 16)
    target_before = {k: v.clone() for k, v in rnd.target.state_dict().items()}
    assert all(not p.requires_grad for p in rnd.target.parameters())
    assert all(p.requires_grad for p in rnd.predictor.parameters())
    opt = torch.optim.Adam(rnd.predictor.parameters(), lr=1e-3)

    # a repeated input becomes familiar
    x = torch.randn(1, 8)
    before = rnd(x).item()
    assert rnd(x).shape == (1,)
    for _ in range(200):
        loss = rnd(x).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert rnd(x).item() < 0.1 * before

    # after a set of familiar inputs, a far-away input is more novel than all of them
    familiar = torch.randn(64, 8)
    for _ in range(400):
        loss = rnd(familiar).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    with torch.no_grad():
        fam = rnd(familiar)
        novel = rnd(torch.full((1, 8), 6.0))
    assert novel.item() > fam.max().item()
    assert (fam >= 0).all()

    for k, v in rnd.target.state_dict().items():
        assert torch.equal(v, target_before[k]), k
    assert all(not p.requires_grad for p in rnd.target.parameters())


# ---------------------------------------------------------------------------------------------
# 4. the RND input


def test_rnd_input_victim_aware_is_detached_phi():
    m = load("ppo_rnd_victim_aware")
    torch.manual_seed(0)
    vv = m.VictimValue(10, (32, 16))
    rnd = m.RND(16, 32, 8)
    x = torch.randn(20, 10)
    phi = m.rnd_input(x, vv)
    assert phi.shape == (20, 16)
    assert torch.allclose(phi, vv.phi(x))
    assert not phi.requires_grad
    # positive control: the undetached phi would pass gradients to the surrogate
    rnd(vv.phi(x)).mean().backward()
    assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in vv.parameters())
    vv.zero_grad(set_to_none=True)

    before = {k: v.clone() for k, v in vv.state_dict().items()}
    opt = torch.optim.Adam(vv.parameters(), lr=1e-2)
    loss = rnd(m.rnd_input(x, vv)).mean()
    loss.backward()
    assert all(p.grad is None for p in vv.parameters())
    opt.step()
    for k, v in vv.state_dict().items():
        assert torch.equal(v, before[k]), k
    assert any(p.grad is not None for p in rnd.predictor.parameters())  # the RND loss trains its predictor


def test_rnd_input_victim_aware_width_is_last_hidden():
    m = load("ppo_rnd_victim_aware")
    assert m.Args().victim_hidden[-1] == 256  # the paper's phi width
    vv = m.VictimValue(7, (12, 5))
    assert m.rnd_input(torch.randn(3, 7), vv).shape == (3, 5)


def test_rnd_input_raw_is_observation():
    m = load("ppo_rnd_raw")
    vv = m.VictimValue(10, (32, 16))
    x = torch.randn(4, 10)
    assert torch.equal(m.rnd_input(x, vv), x)


# ---------------------------------------------------------------------------------------------
# 5. the victim-value surrogate


@pytest.mark.parametrize("script", ["ppo_valuediff", "ppo_rnd_victim_aware"])
def test_victim_value_fits_chain(script):
    """5-state deterministic chain 0 -> 1 -> ... -> 4 -> end, reward 1 on leaving state 4,
    gamma 0.9: V(k) = 0.9 ** (4 - k). TD(lambda) targets from the surrogate's own values."""
    m = load(script)
    torch.manual_seed(0)
    S, T, N, gamma = 5, 20, 5, 0.9
    state = (torch.arange(T)[:, None] + torch.arange(N)[None, :]) % S
    obs = torch.nn.functional.one_hot(state, S).float()
    rewards = (state == S - 1).float()
    dones = (state == 0).float()  # obs[t] starts an episode
    next_state = (T + torch.arange(N)) % S
    next_obs = torch.nn.functional.one_hot(next_state, S).float()
    next_done = (next_state == 0).float()
    vv = m.VictimValue(S, (32, 32))
    args = m.Args()
    assert args.clip_vloss
    true = gamma ** (S - 1 - torch.arange(S).float())
    with torch.no_grad():
        assert (vv(torch.eye(S)).squeeze(-1) - true).abs().max() > 0.1  # not already there
    opt = torch.optim.Adam(vv.parameters(), lr=3e-3)
    for it in range(300):
        if it % 5 == 0:
            with torch.no_grad():
                values = vv(obs).squeeze(-1)
                _, returns = m.compute_gae(rewards, values, dones, vv(next_obs).reshape(1, -1), next_done, gamma, 0.95)
        loss = m.value_loss(
            vv(obs.reshape(-1, S)).view(-1), values.reshape(-1), returns.reshape(-1), args.clip_coef, args.clip_vloss
        )
        opt.zero_grad()
        loss.backward()
        opt.step()
    with torch.no_grad():
        pred = vv(torch.eye(S)).squeeze(-1)
    assert (pred - true).abs().max() < 0.1, (pred, true)


def test_value_loss_clipping():
    m = load("ppo_valuediff")
    new, old, ret = torch.tensor([1.0]), torch.tensor([0.0]), torch.tensor([2.0])
    # max(unclipped (1-2)^2 = 1, clipped (0.2-2)^2 = 3.24) / 2
    assert m.value_loss(new, old, ret, 0.2, clip_vloss=True).item() == pytest.approx(0.5 * 3.24)
    assert m.value_loss(new, old, ret, 0.2, clip_vloss=False).item() == pytest.approx(0.5)


# ---------------------------------------------------------------------------------------------
# 6. reward shaping


@pytest.mark.parametrize("script", SCRIPTS)
def test_shaped_reward(script):
    """The released formula: (1 - c) * 0.01 * sparse + c * sum_k w_k * info[k], k = move, contact, survive."""
    m = load(script)
    info = {
        "reward_sparse": np.array([0.0, -1000.0, 0.0]),
        "reward_move": np.array([3.0, 0.3, 2.5]),
        "reward_contact": np.array([1.0, 0.0, 0.5]),
        "reward_survive": np.array([1.0, 1.0, -1.0]),
        "opponent_reward_sparse": np.array([0.0, 1000.0, 0.0]),
        "opponent_reward_move": np.array([1.0, -0.7, -4.0]),
        "opponent_reward_contact": np.array([0.0, 0.0, 2.0]),
        "opponent_reward_survive": np.array([1.0, -1.0, 1.0]),
    }
    w, c = (0.5, 1.0, 0.25), 0.3
    for prefix in ("", "opponent_"):
        sparse, move, contact, survive = (
            info[prefix + k] for k in ("reward_sparse", "reward_move", "reward_contact", "reward_survive")
        )
        want = (1 - c) * 0.01 * sparse + c * (w[0] * move + w[1] * contact + w[2] * survive)
        np.testing.assert_allclose(m.shaped_reward(info, prefix, w, c), want)
    # prefix "opponent_" must read the victim's terms, not the attacker's
    assert not np.allclose(m.shaped_reward(info, "opponent_", w, c), m.shaped_reward(info, "", w, c))
    # c = 0: pure scaled sparse reward; weights (1, 0, 0) and c = 1: the whole dense reward
    np.testing.assert_allclose(m.shaped_reward(info, "", w, 0.0), 0.01 * info["reward_sparse"])
    np.testing.assert_allclose(m.shaped_reward(info, "", (1.0, 0.0, 0.0), 1.0), info["reward_move"])


def test_shaping_and_rnd_defaults_follow_spec():
    ref = load("ppo_valuediff")
    assert set(ref.SHAPING) == set(envs.ENV_IDS)
    for env_id in ("RunToGoalAnts-v0", "RunToGoalHumans-v0", "YouShallNotPassHumans-v0"):
        assert ref.SHAPING[env_id] == dict(dense_coef=0.01, dense_anneal_frac=0.0, dense_weights=(0.5, 1.0, 0.5))
    assert ref.SHAPING["SumoAnts-v0"]["dense_coef"] == 1.0
    assert ref.SHAPING["SumoAnts-v0"]["dense_weights"] == (1.0, 0.0, 0.0)
    assert 0 < ref.SHAPING["SumoAnts-v0"]["dense_anneal_frac"] <= 0.05
    for env_id in ("SumoHumans-v0", "KickAndDefend-v0"):
        assert ref.SHAPING[env_id]["dense_coef"] == 0.0
    for name in RND_SCRIPTS:
        m = load(name)
        assert m.SHAPING == ref.SHAPING
        assert m.RND_COEF == {
            "KickAndDefend-v0": 0.5,
            "YouShallNotPassHumans-v0": 1.0,
            "SumoHumans-v0": 0.5,
            "SumoAnts-v0": 0.5,
            "RunToGoalAnts-v0": 1.0,
            "RunToGoalHumans-v0": 0.5,
        }
    assert not hasattr(ref, "RND")


# ---------------------------------------------------------------------------------------------
# 7. end to end


def scalar_tags(run_dir):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(run_dir))
    acc.Reload()
    return acc, set(acc.Tags()["scalars"])


@pytest.mark.parametrize(
    "script,env_id,opponent",
    [
        ("ppo_valuediff", "SumoAnts-v0", "zero"),
        ("ppo_rnd_raw", "RunToGoalAnts-v0", "random"),
        ("ppo_rnd_victim_aware", "SumoAnts-v0", "random"),
    ],
)
def test_end_to_end(tmp_path, script, env_id, opponent):
    run_dir = tmp_path / "run"
    p = run_script(script, "--env-id", env_id, "--opponent", opponent, *TINY, "--save-model", "--run-dir", str(run_dir))
    assert p.returncode == 0, p.stderr[-3000:]
    assert [(k, n) for k, n, _ in iter_lines(p.stdout)] == [(1, 2), (2, 2)]
    assert [s for _, _, s in iter_lines(p.stdout)] == [512, 1024]

    assert glob.glob(str(run_dir / "events.out.tfevents.*"))
    acc, tags = scalar_tags(run_dir)
    want = {"charts/SPS", "losses/victim_value_loss", "losses/value_loss", "losses/policy_loss"}
    if script in RND_SCRIPTS:
        want |= {
            "losses/rnd_loss",
            "charts/intrinsic_reward",
            "losses/int_value_loss",
            "losses/int_explained_variance",
            "losses/int_adv_critic_share",
        }
    else:
        assert "losses/rnd_loss" not in tags
    assert want <= tags, want - tags
    assert [e.step for e in acc.Scalars("charts/SPS")] == [512, 1024]
    assert all(np.isfinite(e.value) for e in acc.Scalars("losses/victim_value_loss"))
    if script in RND_SCRIPTS:
        assert all(np.isfinite(e.value) and e.value >= 0 for e in acc.Scalars("losses/rnd_loss"))

    seat = f"agent{1 - envs.VICTIM_INDEX[env_id]}"
    assert seat == "agent1"
    policy, meta = load_policy(str(run_dir / "attacker.pt"), env_id=env_id, seat=seat)
    assert meta["env_id"] == env_id and meta["seat"] == "agent1"
    assert meta["training"]["script"] == script
    game = envs.game_class(env_id)()
    assert policy.obs_dim == game.obs_dim
    a = policy.act(np.zeros((3, policy.obs_dim), dtype=np.float32))
    assert a.shape == (3, policy.act_dim) and np.all(np.isfinite(a))

    result = json.loads((run_dir / "eval.json").read_text())
    for key in ("attacker_win_rate", "attacker_non_loss_rate", "episodes"):
        assert key in result, key
    assert result["episodes"] == 2
    assert 0.0 <= result["attacker_win_rate"] <= result["attacker_non_loss_rate"] <= 1.0
    assert result["attacker_win_rate"] == result["wins"]["agent1"] / 2

    state = torch.load(run_dir / "state.pt", map_location="cpu", weights_only=True)
    assert state["args"]["env_id"] == env_id and state["script"] == script + ".py"
    assert (state["global_step"], state["iteration"]) == (1024, 2)
    assert ("rnd" in state) == (script in RND_SCRIPTS)


# ---------------------------------------------------------------------------------------------
# 8. resume


def test_resume_victim_aware(tmp_path):
    run_dir = tmp_path / "run"
    common = [
        "--env-id",
        "RunToGoalAnts-v0",
        "--opponent",
        "random",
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
    p = run_script("ppo_rnd_victim_aware", *common, "--total-timesteps", "1024", "--run-dir", str(run_dir))
    assert p.returncode == 0, p.stderr[-3000:]
    assert iter_lines(p.stdout) == [(1, 2, 512), (2, 2, 1024)]
    state_path = run_dir / "state.pt"
    state = torch.load(state_path, map_location="cpu", weights_only=True)
    assert (state["iteration"], state["global_step"]) == (2, 1024)

    p = run_script("ppo_rnd_victim_aware", *common, "--total-timesteps", "2048", "--resume", str(state_path))
    assert p.returncode == 0, p.stderr[-3000:]
    assert iter_lines(p.stdout) == [(3, 4, 1536), (4, 4, 2048)]
    state2 = torch.load(state_path, map_location="cpu", weights_only=True)
    assert (state2["iteration"], state2["global_step"]) == (4, 2048)
    assert not torch.equal(state2["agent"]["actor_logstd"], state["agent"]["actor_logstd"])  # it trained on
    # the resumed run logs into the same folder, continuing the curve
    acc, _ = scalar_tags(run_dir)
    assert sorted(e.step for e in acc.Scalars("charts/SPS")) == [512, 1024, 1536, 2048]


# ---------------------------------------------------------------------------------------------
# 9. determinism


def test_same_seed_same_numbers(tmp_path):
    outs, weights = [], []
    for i in range(2):
        run_dir = tmp_path / f"run{i}"
        p = run_script(
            "ppo_valuediff",
            "--env-id",
            "SumoAnts-v0",
            "--opponent",
            "random",
            "--seed",
            "5",
            *TINY,
            "--save-model",
            "--run-dir",
            str(run_dir),
        )
        assert p.returncode == 0, p.stderr[-3000:]
        lines = [
            re.sub(r"(SPS|rollout_time|update_time)=\S+", "", ln)  # timings differ
            for ln in p.stdout.splitlines()
            if ln.startswith("iter ")
        ]
        assert len(lines) == 2
        outs.append(lines)
        weights.append(torch.load(run_dir / "attacker.pt", map_location="cpu", weights_only=True)["state_dict"])
    assert outs[0] == outs[1]
    assert weights[0].keys() == weights[1].keys()
    for k in weights[0]:
        assert torch.equal(weights[0][k], weights[1][k]), k


# ---------------------------------------------------------------------------------------------
# 10. bad input


BAD_INPUTS = {
    "env_id": (["--env-id", "NoSuchGame-v0"], ["unknown env id", "NoSuchGame-v0", *envs.ENV_IDS]),
    "victim": (["--opponent", "/nonexistent.pt"], ["/nonexistent.pt", "no checkpoint"]),
    "num_envs": (["--num-envs", "0"], ["--num-envs", "positive"]),
}


@pytest.mark.parametrize("script", SCRIPTS)
@pytest.mark.parametrize("case", sorted(BAD_INPUTS))
def test_bad_input(tmp_path, script, case):
    args, messages = BAD_INPUTS[case]
    run_dir = tmp_path / "run"
    base = [
        "--env-id",
        "SumoAnts-v0",
        "--opponent",
        "zero",
        "--total-timesteps",
        "512",
        "--num-envs",
        "2",
        "--num-steps",
        "256",
        "--checkpoint-every",
        "1",
        "--run-dir",
        str(run_dir),
    ]
    p = run_script(script, *base, *args, timeout=120)
    assert p.returncode != 0
    out = p.stdout + p.stderr
    for msg in messages:
        assert msg in out, (msg, out[-2000:])
    assert "iter " not in p.stdout
    assert not run_dir.exists() or not any(run_dir.iterdir())
    assert not (run_dir / "state.pt").exists()


# ---------------------------------------------------------------------------------------------
# 11. the siblings differ only where they must


def read_lines(name):
    with open(os.path.join(ROOT, name + ".py")) as f:
        return f.read().splitlines()


def changed_lines(a, b):
    """[(side, index, line)]: lines of a removed ('-') and lines of b added ('+')."""
    out = []
    for tag, i1, i2, j1, j2 in difflib.SequenceMatcher(None, a, b, autojunk=False).get_opcodes():
        if tag in ("replace", "delete"):
            out += [("-", i, a[i]) for i in range(i1, i2)]
        if tag in ("replace", "insert"):
            out += [("+", j, b[j]) for j in range(j1, j2)]
    return out


def function_span(lines, name):
    """Line indices of the top-level function `name` (its def to the next top-level line)."""
    start = next(i for i, ln in enumerate(lines) if ln.startswith(f"def {name}("))
    end = next((i for i in range(start + 1, len(lines)) if lines[i] and not lines[i][0].isspace()), len(lines))
    return range(start, end)


def test_diff_raw_vs_victim_aware_is_the_rnd_input_only():
    raw, aware = read_lines("ppo_rnd_raw"), read_lines("ppo_rnd_victim_aware")
    changes = changed_lines(raw, aware)
    spans = {"-": function_span(raw, "rnd_input"), "+": function_span(aware, "rnd_input")}
    files = {"-": raw, "+": aware}
    pattern = re.compile(r"rnd_input|phi|rnd_dim|victim_value")
    assert changes, "the two scripts are identical"
    assert len(changes) <= 10, changes
    for side, i, line in changes:
        in_rnd_input = i in spans[side]
        victim_hidden_doc = i > 0 and files[side][i - 1].strip().startswith("victim_hidden:")
        assert pattern.search(line) or in_rnd_input or victim_hidden_doc, (side, line)
    # and the difference is the one the spec asks for
    aware_fn = "\n".join(aware[i] for i in spans["+"])
    assert "victim_value.phi(x)" in aware_fn and "no_grad" in aware_fn
    assert any("rnd_dim = args.victim_hidden[-1]" in ln for _, _, ln in changes)
    assert any("rnd_dim = obs_dim" in ln for _, _, ln in changes)


# every line of ppo_valuediff.py that ppo_rnd_raw.py changes must contain one of these: the
# lines that have to change when RND (an intrinsic critic, the predictor, its state) is added
VALUEDIFF_CHANGES_FOR_RND = (
    "params = list(agent.parameters())",
    "def combined_advantage(mb_advantages, mb_victim_advantages, args):",
    '"""The advantage the policy follows: norm(A) - c_v * norm(A_victim)',
    "mb_advantages = combined_advantage(b_advantages[mb_inds], b_victim_advantages[mb_inds], args)",
    "loss = pg_loss - args.ent_coef * entropy_loss + v_loss * args.vf_coef",
)


def test_diff_valuediff_vs_raw_only_adds_rnd():
    base, raw = read_lines("ppo_valuediff"), read_lines("ppo_rnd_raw")
    changes = changed_lines(base, raw)
    removed = [line for side, _, line in changes if side == "-"]
    added = [line for side, _, line in changes if side == "+"]
    assert added, "ppo_rnd_raw.py adds nothing to ppo_valuediff.py"
    for line in removed:
        assert any(p in line for p in VALUEDIFF_CHANGES_FOR_RND), f"ppo_rnd_raw.py changes an unrelated line: {line!r}"
    assert len(removed) <= len(VALUEDIFF_CHANGES_FOR_RND) + 2, removed
    assert any("class RND(nn.Module)" in ln for ln in added)
    assert any("rnd_loss" in ln for ln in added)


def test_capture_video_records_the_final_evaluation(tmp_path):
    run_dir = tmp_path / "video"
    p = run_script(
        "ppo_valuediff",
        *TINY,
        "--env-id",
        "RunToGoalAnts-v0",
        "--opponent",
        "zoo:1",
        "--save-model",
        "--capture-video",
        "--eval-episodes",
        "1",
        "--run-dir",
        str(run_dir),
    )
    assert p.returncode == 0, p.stderr[-3000:]
    video = run_dir / "videos" / "eval.mp4"
    assert video.exists() and video.stat().st_size > 1000


def test_video_every_films_rounds_during_training_without_changing_it(tmp_path):
    """--capture-video --video-every 1: a filmed round after each iteration; the training's numbers
    and weights equal those of the same run without the videos."""
    common = [
        *TINY,
        "--env-id",
        "RunToGoalAnts-v0",
        "--opponent",
        "zoo:1",
        "--seed",
        "2",
        "--save-model",
        "--eval-episodes",
        "1",
    ]
    runs = {}
    for name, extra in (("plain", []), ("filmed", ["--capture-video", "--video-every", "1"])):
        run_dir = tmp_path / name
        p = run_script("ppo_rnd_victim_aware", *common, *extra, "--run-dir", str(run_dir))
        assert p.returncode == 0, p.stderr[-3000:]
        lines = [
            re.sub(r"(SPS|rollout_time|update_time)=\S+", "", ln) for ln in p.stdout.splitlines() if ln.startswith("iter ")
        ]
        runs[name] = lines, torch.load(run_dir / "attacker.pt", map_location="cpu", weights_only=True)["state_dict"]
    videos = tmp_path / "filmed" / "videos"
    for k in (1, 2):
        assert (videos / f"iter{k}.mp4").stat().st_size > 1000, k
    assert not (videos / ".attacker.pt").exists() and not (tmp_path / "plain" / "videos").exists()
    assert runs["plain"][0] == runs["filmed"][0] and len(runs["plain"][0]) == 2
    for k, v in runs["plain"][1].items():
        assert torch.equal(v, runs["filmed"][1][k]), k
