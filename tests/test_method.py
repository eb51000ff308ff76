"""The method of the attack scripts, tested by its behaviour: each test here fails when the
method is broken in the way its docstring names (a flipped sign, a dropped loss term, an
unclipped reward, a shaping that means something else than the released configs)."""

import os
import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest
import torch

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

import envs  # noqa: E402
from tests.test_attacks import RND_SCRIPTS, SCRIPTS, load  # noqa: E402

# ---------------------------------------------------------------------------------------------
# shaping: the games' info terms mean what the released configs weighted


def engine_infos(env_id, steps=40, seed=0):
    """Per-step infos of the attacker's side, both players standing still (zero actions)."""
    env = envs.make_vec(env_id, 4, opponent="zero", seed=seed)
    env.reset(seed=seed)
    out = []
    for _ in range(steps):
        _, reward, term, trunc, info = env.step(np.zeros(env.action_space.shape, dtype=np.float32))
        out.append((reward, info))
    env.close()
    return out


@pytest.mark.parametrize("env_id", envs.ENV_IDS)
def test_info_terms_have_the_released_meaning(env_id):
    """reward = reward_sparse + reward_move; reward_move is every dense term, costs subtracted;
    the costs reward_ctrl and reward_contact are positive magnitudes."""
    for reward, info in engine_infos(env_id, steps=10):
        for prefix in ("", "opponent_"):
            terms = {k[len(prefix) :]: v for k, v in info.items() if k.startswith(prefix + "reward_")}
            if prefix == "":
                terms = {k: v for k, v in terms.items() if not k.startswith("opponent_")}
            assert (terms["reward_ctrl"] >= 0).all() and (terms["reward_contact"] >= 0).all()
            others = sum(
                v for k, v in terms.items() if k not in ("reward_move", "reward_sparse", "reward_ctrl", "reward_contact")
            )
            np.testing.assert_allclose(terms["reward_move"], others - terms["reward_ctrl"] - terms["reward_contact"])
        np.testing.assert_allclose(reward, info["reward_sparse"] + info["reward_move"])
        np.testing.assert_allclose(info["opponent_reward"], info["opponent_reward_sparse"] + info["opponent_reward_move"])


def test_runtogoalants_dense_reward_is_the_released_mix():
    """RunToGoalAnts: 0.5 * move + 1 * contact + 0.5 * survive
    = 0.5 * progress - 0.5 * ctrl + 0.5 * contact + 1.0 * survive."""
    m = load("ppo_valuediff")
    w = m.SHAPING["RunToGoalAnts-v0"]["dense_weights"]
    rng = np.random.default_rng(0)
    fwd, ctrl, contact = rng.normal(size=5), rng.uniform(0, 2, 5), rng.uniform(0, 1, 5)
    survive = np.array([1.0, -1.0, 1.0, 1.0, -1.0])
    info = {
        "reward_sparse": np.zeros(5),
        "reward_forward": fwd,
        "reward_ctrl": ctrl,
        "reward_contact": contact,
        "reward_survive": survive,
        "reward_move": fwd - ctrl - contact + survive,
    }
    np.testing.assert_allclose(m.shaped_reward(info, "", w, 1.0), 0.5 * fwd - 0.5 * ctrl + 0.5 * contact + 1.0 * survive)
    for reward, info in engine_infos("RunToGoalAnts-v0", steps=20):  # and on the engine's own infos
        want = 0.5 * info["reward_forward"] - 0.5 * info["reward_ctrl"] + 0.5 * info["reward_contact"] + info["reward_survive"]
        np.testing.assert_allclose(m.shaped_reward(info, "", w, 1.0), want, atol=1e-12)


def test_sumoants_standing_attacker_earns_a_positive_dense_reward():
    """SumoAnts' dense reward is the whole dense reward, survive bonus included: standing pays
    (an early end of the round must not pay while c is large)."""
    m = load("ppo_valuediff")
    w = m.SHAPING["SumoAnts-v0"]["dense_weights"]
    dense = np.array([m.shaped_reward(info, "", w, 1.0) for _, info in engine_infos("SumoAnts-v0", steps=60)])
    assert dense[20:].min() > 0, dense.min(1)  # once landed on the ring
    assert dense.mean() > 0


@pytest.mark.parametrize("env_id", ["SumoHumans-v0", "KickAndDefend-v0"])
def test_pure_sparse_games_have_no_dense_reward(env_id):
    m = load("ppo_valuediff")
    s = m.SHAPING[env_id]
    for _, info in engine_infos(env_id, steps=3):
        np.testing.assert_array_equal(
            m.shaped_reward(info, "", s["dense_weights"], s["dense_coef"]), 0.01 * info["reward_sparse"]
        )


# ---------------------------------------------------------------------------------------------
# the scaled rewards are clipped


@pytest.mark.parametrize("script", SCRIPTS)
def test_scaled_rewards_stay_within_the_clip(script):
    m = load(script)
    assert m.Args().reward_clip == 10.0
    rng = np.random.default_rng(0)
    rewards = rng.normal(0, 0.1, size=(2000, 4))
    rewards[rng.random((2000, 4)) < 0.002] = 1000.0  # rare terminal rewards, as the sparse outcome
    dones = rewards > 100

    def scaled(clip):
        scaler = m.RewardScaler(4, 0.99, clip=clip)
        return np.array([scaler(r, d) for r, d in zip(rewards, dones)])

    assert np.abs(scaled(np.inf)).max() > 10.0  # this stream does exceed the clip unclipped
    out = scaled(m.Args().reward_clip)
    assert np.abs(out).max() <= 10.0 and np.isclose(np.abs(out).max(), 10.0)
    if script in RND_SCRIPTS:  # the intrinsic scaler clips too
        novelty = np.abs(rng.normal(0, 0.01, size=(2000, 4)))
        novelty[5, 0] = 50.0  # one very novel state
        assert np.abs(m.IntrinsicRewardScaler(4, 0.99, clip=np.inf)(novelty)).max() > 10.0
        assert np.abs(m.IntrinsicRewardScaler(4, 0.99, clip=10.0)(novelty)).max() == 10.0


# ---------------------------------------------------------------------------------------------
# the victim term pushes the victim's value down


def mean_action_shift(m, advantages_of):
    """One PPO step of the script's Agent on a toy batch, the advantage given by
    `advantages_of(marked)`, `marked` = 1 for the actions above the policy's mean: returns how
    far the mean action moved."""
    torch.manual_seed(0)
    agent = m.Agent(3, 1)
    obs = torch.randn(512, 3)
    with torch.no_grad():
        actions, logprobs, _, _ = agent.get_action_and_value(obs)
        mean_before = agent.actor_mean(obs).mean().item()
        marked = (actions[:, 0] > agent.actor_mean(obs)[:, 0]).float()
    mb_advantages = advantages_of(marked)
    optimizer = torch.optim.Adam(agent.parameters(), lr=1e-2)
    _, newlogprob, _, _ = agent.get_action_and_value(obs, actions)
    ratio = (newlogprob - logprobs).exp()
    pg_loss = torch.max(-mb_advantages * ratio, -mb_advantages * torch.clamp(ratio, 0.8, 1.2)).mean()
    optimizer.zero_grad()
    pg_loss.backward()
    optimizer.step()
    with torch.no_grad():
        return agent.actor_mean(obs).mean().item() - mean_before


ARGS = SimpleNamespace(norm_adv=True, victim_coef=1.0, rnd_coef=1.0, clip_coef=0.2)


@pytest.mark.parametrize("script", SCRIPTS)
def test_victim_advantage_lowers_the_action_that_raises_the_victims_value(script):
    """One PPO step on a toy batch whose only signal is the victim's advantage (the actions
    above the policy's mean raise the victim's value) moves the mean action down."""
    m = load(script)
    extra = (torch.zeros(512),) if script in RND_SCRIPTS else ()
    shift = mean_action_shift(m, lambda marked: m.combined_advantage(torch.zeros(512), 2 * marked - 1, ARGS, *extra))
    assert shift < -1e-3


@pytest.mark.parametrize("script", RND_SCRIPTS)
def test_intrinsic_advantage_raises_the_novel_action(script):
    """The intrinsic term enters with a plus: the actions with a positive A_int become likelier."""
    m = load(script)
    shift = mean_action_shift(m, lambda marked: m.combined_advantage(torch.zeros(512), torch.zeros(512), ARGS, 2 * marked - 1))
    assert shift > 1e-3


# ---------------------------------------------------------------------------------------------
# the intrinsic critic learns


@pytest.mark.parametrize("script", RND_SCRIPTS)
def test_intrinsic_critic_fits_a_constant_reward_chain(script):
    """Non-episodic returns of a constant intrinsic reward along a chain of states: the
    script's intrinsic critic, trained with its loss, explains them and every parameter moves."""
    m = load(script)
    torch.manual_seed(0)
    T, N, D = 128, 4, 6
    t = torch.arange(T, dtype=torch.float32)[:, None, None].expand(T, N, 1) / T
    obs = torch.cat([t, torch.sin(3 * t), torch.cos(3 * t), torch.randn(T, N, D - 3) * 0.01], -1)
    critic = m.intrinsic_critic(D)
    before = [p.detach().clone() for p in critic.parameters()]
    with torch.no_grad():
        values = critic(obs).squeeze(-1)
    _, returns = m.compute_gae(torch.ones(T, N), values, torch.zeros(T, N), torch.zeros(1, N), torch.zeros(N), 0.99, 0.95)
    optimizer = torch.optim.Adam(critic.parameters(), lr=3e-3)
    x, y = obs.reshape(-1, D), returns.reshape(-1)
    for _ in range(300):
        loss = m.value_loss(critic(x).view(-1), values.reshape(-1), y, 0.2, clip_vloss=False)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    with torch.no_grad():
        pred = critic(x).view(-1)
    ev = 1 - torch.var(y - pred) / torch.var(y)
    assert ev > 0.9, ev
    assert all(not torch.equal(a, b) for a, b in zip(before, critic.parameters()))


def _state(run_dir):
    return torch.load(os.path.join(run_dir, "state.pt"), map_location="cpu", weights_only=True)


TINY_RUN = [
    "--env-id",
    "RunToGoalAnts-v0",
    "--opponent",
    "random",
    "--total-timesteps",
    "1024",
    "--num-envs",
    "2",
    "--num-steps",
    "256",
    "--num-minibatches",
    "2",
    "--update-epochs",
    "2",
    "--seed",
    "4",
]


def _run(script, run_dir, *extra):
    p = subprocess.run(
        [sys.executable, script + ".py", *TINY_RUN, "--run-dir", str(run_dir), *extra],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert p.returncode == 0, p.stderr[-3000:]
    return _state(run_dir)


def test_same_seed_same_initial_networks_and_every_module_trains(tmp_path):
    """With a learning rate of 0 the saved networks are the initial ones: the three scripts
    start from the same actor, critic and surrogate. Trained, every parameter of the actor,
    the critics, the surrogate and the RND predictor moves (a dropped loss term leaves its
    module at its initial values), and the RND target stays fixed."""
    init = {s: _run(s, tmp_path / f"{s}_init", "--learning-rate", "0") for s in SCRIPTS}
    for s in RND_SCRIPTS:
        for name in ("agent", "victim_value"):
            for k, v in init["ppo_valuediff"][name].items():
                assert torch.equal(v, init[s][name][k]), (s, name, k)
    for s in RND_SCRIPTS:
        trained = _run(s, tmp_path / s)
        for name in ("agent", "victim_value", "int_critic"):
            for k, v in init[s][name].items():
                assert not torch.equal(v, trained[name][k]), f"{s}: {name}.{k} did not train"
        for k, v in init[s]["rnd"].items():
            assert torch.equal(v, trained["rnd"][k]) == k.startswith("target"), f"{s}: rnd.{k}"


# ---------------------------------------------------------------------------------------------
# the rollout: actions per step, their log-probabilities and values once per rollout


@pytest.mark.parametrize("script", SCRIPTS)
def test_rollouts_old_logprobs_are_the_taken_actions(tmp_path, script):
    """At a learning rate of 0 the policy never changes, so the update's first ratio is 1 exactly
    when the rollout's stored log-probabilities (computed once after the rollout) belong to the
    actions taken: the approximate KL is 0 and nothing is clipped. Stale or missing ones are not."""
    from tests.test_attacks import scalar_tags

    _run(script, tmp_path / "run", "--learning-rate", "0")
    acc, tags = scalar_tags(tmp_path / "run")
    for tag in ("losses/old_approx_kl", "losses/approx_kl", "losses/clipfrac"):
        values = [e.value for e in acc.Scalars(tag)]
        assert values and max(abs(v) for v in values) < 1e-5, (tag, values)


@pytest.mark.parametrize("script", SCRIPTS + ("adv_retrain",))
def test_per_step_sampling_is_the_distributions_draw_and_batch_logprobs_match(script):
    """sample_action draws what get_action_and_value would (same RNG state, same action), and the
    log-probabilities and values computed for the whole rollout afterwards equal the per-step ones:
    the rollout's old log-probabilities are those of the actions actually taken."""
    mod = load(script)
    torch.manual_seed(0)
    agent = mod.Agent(12, 3)
    with torch.no_grad():
        agent.actor_logstd.fill_(-0.7)
    xs = torch.randn(5, 4, 12)  # (steps, envs, obs)
    torch.manual_seed(1)
    fast = [agent.sample_action(x) for x in xs]
    torch.manual_seed(1)
    with torch.no_grad():
        slow = [agent.get_action_and_value(x) for x in xs]
    for a, (b, _, _, _) in zip(fast, slow):
        assert torch.equal(a, b)
    with torch.no_grad():
        _, logprob, _, value = agent.get_action_and_value(xs.reshape(-1, 12), torch.stack(fast).reshape(-1, 3))
    torch.testing.assert_close(logprob.view(5, 4), torch.stack([s[1] for s in slow]))
    torch.testing.assert_close(value.view(5, 4), torch.stack([s[3].flatten() for s in slow]))
