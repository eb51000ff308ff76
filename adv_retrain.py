# Victim retraining against a mixture of fixed opponents (adversaries and the regular agent): docs/defences.md
import os
import random
import time
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn as nn
import torch.optim as optim
import tyro
from torch.distributions.normal import Normal
from torch.utils.tensorboard import SummaryWriter

import envs
from envs.mixture import OpponentMixture
from envs.opponents import make_opponent
from envs.policy import CheckpointError, atomic_save, export_policy, load_policy, mlp, save_policy, with_heading_inputs
from envs.runs import RunError, StopSignal, load_state, new_run_dir, resumed_args
from envs.zoo import zoo_path

# What a resumed run may change; everything else defines the run and must stay as saved.
RESUMABLE = ("resume", "run_dir", "overwrite", "total_timesteps", "num_iterations", "track", "wandb_project_name",
             "wandb_entity", "capture_video", "save_model", "eval_episodes", "checkpoint_every", "update_threads")


@dataclass
class Args:
    exp_name: str = os.path.basename(__file__)[: -len(".py")]
    """the name of this experiment"""
    seed: int = 1
    """seed of the experiment"""
    torch_deterministic: bool = True
    """sets `torch.backends.cudnn.deterministic` (on by default; CPU runs repeat exactly either way)"""
    update_threads: int = 0
    """torch threads of the update phase (0: one per core this process may run on, its CPU affinity); the rollout uses one, its batches of num_envs rows are too small to gain from more"""
    track: bool = False
    """if toggled, this experiment will be tracked with Weights and Biases"""
    wandb_project_name: str = "adversarial-mujoco"
    """the wandb's project name"""
    wandb_entity: str | None = None
    """the entity (team) of wandb's project"""
    capture_video: bool = False
    """whether to capture videos of the final evaluation (in `runs/{run_name}/videos`)"""
    save_model: bool = False
    """whether to save the retrained victim to `runs/{run_name}/policy.pt` and evaluate it against each opponent (`eval.json`)"""
    eval_episodes: int = 100
    """rounds of the final evaluation against each opponent, both players deterministic"""
    checkpoint_every: int = 10
    """write the full training state to `runs/{run_name}/state.pt` every this many iterations (0: never)"""
    resume: str | None = None
    """path to a `state.pt`: continue that run (same folder, same curve)"""
    run_dir: str | None = None
    """folder of the run (default `runs/{env_id}__{exp_name}__{seed}__{time}`); one that holds a run is refused"""
    overwrite: bool = False
    """let a new run replace the run in `--run-dir` (deleting its files)"""

    # Algorithm specific arguments
    env_id: str = "SumoAnts-v0"
    """the id of the game: RunToGoalAnts-v0, RunToGoalHumans-v0, YouShallNotPassHumans-v0, SumoAnts-v0, SumoHumans-v0, KickAndDefend-v0"""
    victim: str = "zoo:1"
    """the victim to retrain, in the victim's seat: `zoo:<id>` or a policy checkpoint (its actor and observation statistics; the critic is new)"""
    adversary: tuple[str, ...] = ()
    """the adversaries, saved attackers (`attacker.pt` of the attack scripts) of the attacker's seat; several share --adversary-prob evenly"""
    adversary_prob: float = 0.8
    """probability that an episode is played against an adversary (drawn per arena at every episode start)"""
    regular: str = "zoo:2"
    """the regular agent of the attacker's seat, played otherwise: `zoo:<id>`, a policy checkpoint, `zero` or `random`"""
    victim_obs_count: float | None = None
    """weight, in observations, of the victim's observation statistics, which go on being updated (default: the steps it was trained for, `training.global_step` of its checkpoint)"""
    total_timesteps: int = 10_000_000
    """total timesteps of the experiments"""
    learning_rate: float = 3e-4
    """the learning rate of the optimizer"""
    num_envs: int = 8
    """the number of parallel game environments"""
    num_steps: int = 2048
    """the number of steps to run in each environment per policy rollout"""
    anneal_lr: bool = False
    """Toggle learning rate annealing for policy and value networks"""
    gamma: float = 0.99
    """the discount factor gamma"""
    gae_lambda: float = 0.95
    """the lambda for the general advantage estimation"""
    num_minibatches: int = 4
    """the number of mini-batches"""
    update_epochs: int = 4
    """the K epochs to update the policy"""
    norm_adv: bool = True
    """Toggles advantages normalization"""
    clip_coef: float = 0.2
    """the surrogate clipping coefficient"""
    clip_vloss: bool = True
    """Toggles whether or not to use a clipped loss for the value function, as per the paper."""
    ent_coef: float = 0.0
    """coefficient of the entropy"""
    vf_coef: float = 0.2
    """coefficient of the value function"""
    max_grad_norm: float = 0.5
    """the maximum norm for the gradient clipping"""
    target_kl: float | None = None
    """the target KL divergence threshold"""
    reward_clip: float = 10.0
    """the scaled rewards are clipped to +-this (stable-baselines' VecNormalize, as the released code; inf: no clip)"""

    # to be filled in runtime
    batch_size: int = 0
    """the batch size (computed in runtime)"""
    minibatch_size: int = 0
    """the mini-batch size (computed in runtime)"""
    num_iterations: int = 0
    """the number of iterations (computed in runtime)"""


def make_opponents(args):
    """The opponent mixture of the attacker's seat: adversary k with probability adversary_prob / K, the regular agent otherwise."""
    seat = 1 - envs.VICTIM_INDEX[args.env_id]
    members = []
    for path in args.adversary:
        try:
            adversary = make_opponent(path, args.env_id, seat)
        except ValueError as e:
            raise CheckpointError(f"--adversary {path}: {e}")
        made_for = getattr(adversary, "meta", {}).get("seat")
        if made_for != f"agent{seat}":  # a saved attacker, not a victim-seat checkpoint mirrored into this seat
            raise CheckpointError(f"--adversary {path}: made for seat {made_for!r}, not the attacker's seat 'agent{seat}'")
        members.append(adversary)
    try:
        members.append(make_opponent(args.regular, args.env_id, seat))
    except ValueError as e:
        raise CheckpointError(f"--regular {args.regular}: {e}")
    k = len(args.adversary)
    names = [f"adversary{i}" for i in range(k)] + ["regular"]
    return OpponentMixture(members, [args.adversary_prob / k] * k + [1.0 - args.adversary_prob], names, seed=args.seed)


def make_env(args, opponents):
    """N arenas for the victim's seat; the opponents (an OpponentMixture) are part of the environment."""
    return envs.make_vec(args.env_id, args.num_envs, opponent=opponents, controlled="victim", seed=args.seed)


def load_victim(args, obs_dim, act_dim):
    """The victim's policy (actor and observation statistics) and its checkpoint's record."""
    seat = envs.VICTIM_INDEX[args.env_id]
    try:
        path = zoo_path(args.env_id, seat, args.victim[4:]) if args.victim.startswith("zoo:") else args.victim
        policy, meta = load_policy(path, env_id=args.env_id, seat=f"agent{seat}", obs_dim=obs_dim, act_dim=act_dim)
    except ValueError as e:
        raise CheckpointError(f"--victim {args.victim}: {e}")
    if policy.obs_clip != 10.0:  # the training loop clips normalised observations at 10, as every script here
        raise CheckpointError(f"--victim {args.victim}: clips its observations at {policy.obs_clip}, this script at 10")
    return policy, meta


def sparse_reward(info):
    """The victim's own outcome reward, 0.01 * reward_sparse (the attack scripts' sparse part); no dense shaping."""
    return 0.01 * info["reward_sparse"]


class RunningMeanStd:
    """Running mean and variance of a stream (Chan et al.'s parallel update)."""

    def __init__(self, shape=()):
        self.mean, self.var, self.count = np.zeros(shape), np.ones(shape), 1e-4

    def update(self, x):
        n = x.shape[0]  # sums, not x.mean(0) and x.var(0): their wrappers cost more than the arithmetic
        batch_mean = x.sum(0) / n
        batch_var = np.square(x - batch_mean).sum(0) / n
        delta, tot = batch_mean - self.mean, self.count + n
        self.mean = self.mean + delta * n / tot
        m2 = self.var * self.count + batch_var * n + delta**2 * self.count * n / tot
        self.var, self.count = m2 / tot, tot

    def normalize(self, x, clip):
        return np.clip((x - self.mean) / np.sqrt(self.var + 1e-8), -clip, clip)

    def state_dict(self):
        return {"mean": torch.tensor(self.mean), "var": torch.tensor(self.var), "count": torch.tensor(self.count)}

    def load_state_dict(self, d):
        self.mean, self.var, self.count = d["mean"].numpy(), d["var"].numpy(), float(d["count"])


class RewardScaler:
    """Divides rewards by the running std of their discounted return (gymnasium's
    NormalizeReward), then clips them to +-clip (stable-baselines' VecNormalize)."""

    def __init__(self, num_envs, gamma, clip=10.0):
        self.rms, self.gamma, self.clip = RunningMeanStd(), gamma, clip
        self.returns = np.zeros(num_envs)

    def __call__(self, reward, done):
        """done: where an episode ended (its return starts again from 0)."""
        self.returns = self.returns * self.gamma + reward
        self.rms.update(self.returns)
        self.returns[done] = 0.0
        return np.clip(reward / np.sqrt(self.rms.var + 1e-8), -self.clip, self.clip)

    def state_dict(self):
        return {"rms": self.rms.state_dict(), "returns": torch.tensor(self.returns)}

    def load_state_dict(self, d):
        self.rms.load_state_dict(d["rms"])
        self.returns = d["returns"].numpy()


def compute_gae(rewards, values, dones, next_value, next_done, gamma, gae_lambda):
    """GAE over a (T, N) rollout; dones[t] = 1 where obs[t] starts a new episode. CleanRL's loop, on numpy views
    of the tensors: an op on a row of N costs about a fifth of torch's there, and the result is bitwise the same."""
    rewards, values, dones, next_value, next_done = (x.numpy() for x in (rewards, values, dones, next_value, next_done))
    advantages = np.zeros_like(rewards)
    lastgaelam = 0
    num_steps = rewards.shape[0]
    for t in reversed(range(num_steps)):
        if t == num_steps - 1:
            nextnonterminal = 1.0 - next_done
            nextvalues = next_value
        else:
            nextnonterminal = 1.0 - dones[t + 1]
            nextvalues = values[t + 1]
        delta = rewards[t] + gamma * nextvalues * nextnonterminal - values[t]
        advantages[t] = lastgaelam = delta + gamma * gae_lambda * nextnonterminal * lastgaelam
    advantages = torch.from_numpy(advantages)
    return advantages, advantages + torch.from_numpy(values)


def value_loss(newvalue, b_values, b_returns, clip_coef, clip_vloss):
    if clip_vloss:
        v_loss_unclipped = (newvalue - b_returns) ** 2
        v_clipped = b_values + torch.clamp(newvalue - b_values, -clip_coef, clip_coef)
        v_loss_clipped = (v_clipped - b_returns) ** 2
        return 0.5 * torch.max(v_loss_unclipped, v_loss_clipped).mean()
    return 0.5 * ((newvalue - b_returns) ** 2).mean()


def standardize(x):
    return (x - x.mean()) / (x.std() + 1e-8)


class Agent(nn.Module):
    def __init__(self, obs_dim, act_dim, hidden=(64, 64), mean_bound=None, heading=None):
        super().__init__()
        self.critic = mlp([obs_dim, 64, 64, 1], out_std=1.0)
        self.actor_mean = mlp([obs_dim, *hidden, act_dim], out_std=0.01)
        self.actor_logstd = nn.Parameter(torch.zeros(1, act_dim))
        self.mean_bound = mean_bound  # a victim with a squashed mean (the humanoids') keeps it: bound * tanh
        self.heading = heading  # a victim with heading inputs keeps them: obs_dim counts them, export_policy records them

    def get_value(self, x):
        return self.critic(x)

    def mean(self, x):
        action_mean = self.actor_mean(x)
        return action_mean if self.mean_bound is None else self.mean_bound * torch.tanh(action_mean)

    def get_action_and_value(self, x, action=None):
        action_mean = self.mean(x)
        action_logstd = self.actor_logstd.expand_as(action_mean)
        action_std = torch.exp(action_logstd)
        probs = Normal(action_mean, action_std)
        if action is None:
            action = probs.sample()
        return action, probs.log_prob(action).sum(1), probs.entropy().sum(1), self.critic(x)

    def sample_action(self, x):
        """The rollout's per-step call: the same draw as get_action_and_value's, without the critic and
        the distribution object (their per-call overhead was most of the step's torch time)."""
        action_mean = self.mean(x)
        return torch.normal(action_mean, torch.exp(self.actor_logstd).expand_as(action_mean))


if __name__ == "__main__":
    args = tyro.cli(Args)
    if args.resume:  # the saved run's settings, the command line on top; checked before anything is written
        try:
            state = load_state(args.resume, os.path.basename(__file__))
            args = resumed_args(Args, state["args"], RESUMABLE, lambda default: tyro.cli(Args, default=default))
        except RunError as e:
            raise SystemExit(f"error: {e}")
    if args.track:  # checked before anything is written
        try:
            import wandb
        except ImportError:
            raise SystemExit("error: --track needs Weights and Biases: pip install wandb (the project's `track` extra)")
    if args.env_id not in envs.ENV_IDS:
        raise SystemExit(f"error: unknown env id {args.env_id!r}; valid ids: {', '.join(envs.ENV_IDS)}")
    if min(args.num_envs, args.num_steps, args.num_minibatches, args.update_epochs, args.total_timesteps) < 1:
        raise SystemExit("error: --num-envs, --num-steps, --num-minibatches, --update-epochs and --total-timesteps must be positive")
    args.batch_size = int(args.num_envs * args.num_steps)
    if args.batch_size % args.num_minibatches:  # a short last minibatch (of one sample: NaN once standardised)
        raise SystemExit(f"error: --num-minibatches {args.num_minibatches} does not divide the batch of --num-envs "
                         f"{args.num_envs} x --num-steps {args.num_steps} = {args.batch_size} steps")
    if not args.adversary:
        raise SystemExit("error: --adversary needs at least one saved attacker (an attacker.pt of the attack scripts)")
    if not 0.0 <= args.adversary_prob <= 1.0:
        raise SystemExit(f"error: --adversary-prob {args.adversary_prob} is not a probability (0 to 1)")
    if args.victim_obs_count is not None and not args.victim_obs_count > 0:
        raise SystemExit("error: --victim-obs-count must be > 0")
    if args.checkpoint_every < 0 or not args.reward_clip > 0:
        raise SystemExit("error: --checkpoint-every must be >= 0 and --reward-clip > 0")
    if args.save_model and args.eval_episodes < 1:
        raise SystemExit("error: --save-model evaluates the retrained victim: --eval-episodes must be >= 1")
    if args.capture_video and not args.save_model:
        raise SystemExit("error: --capture-video records the final evaluation, which needs --save-model")
    if args.resume and args.run_dir and os.path.abspath(args.run_dir) != os.path.dirname(os.path.abspath(args.resume)):
        raise SystemExit(f"error: --resume continues in the folder of {args.resume}; --run-dir {args.run_dir} differs")
    args.minibatch_size = int(args.batch_size // args.num_minibatches)
    args.num_iterations = max(1, args.total_timesteps // args.batch_size)
    run_name = f"{args.env_id}__{args.exp_name}__{args.seed}__{int(time.time())}"

    # env setup (before any logging: a missing or mismatched victim, adversary or regular checkpoint fails here)
    try:
        opponents = make_opponents(args)
        envs_ = make_env(args, opponents)
        obs_dim = envs_.single_observation_space.shape[0]
        act_dim = envs_.single_action_space.shape[0]
        victim, victim_meta = load_victim(args, obs_dim, act_dim)
    except ValueError as e:  # includes envs.policy.CheckpointError
        raise SystemExit(f"error: {e}")
    victim_steps = int((victim_meta.get("training") or {}).get("global_step", 0))
    if args.victim_obs_count is None:
        if victim_steps < 1:
            raise SystemExit(f"error: --victim {args.victim} records no training steps: give --victim-obs-count")
        args.victim_obs_count = float(victim_steps)
    if args.resume:
        run_dir = os.path.dirname(os.path.abspath(args.resume))
        global_step, start_iteration = int(state["global_step"]), int(state["iteration"]) + 1
    else:
        try:
            run_dir = new_run_dir(args.run_dir, f"runs/{run_name}", args.overwrite)
        except RunError as e:
            raise SystemExit(f"error: {e}")
        global_step, start_iteration = 0, 1
    args.run_dir, run_name = run_dir, os.path.basename(run_dir)

    if args.track:
        wandb.init(project=args.wandb_project_name, entity=args.wandb_entity, sync_tensorboard=True,
                   config=vars(args), name=run_name, save_code=True)
    # a resumed run's curve goes on from its saved step: what was logged after it is dropped (purge_step)
    writer = SummaryWriter(run_dir, purge_step=global_step + 1 if args.resume else None)
    writer.add_text(
        "hyperparameters",
        "|param|value|\n|-|-|\n%s" % ("\n".join([f"|{key}|{value}|" for key, value in vars(args).items()])),
    )

    # TRY NOT TO MODIFY: seeding
    random.seed(args.seed)
    np.random.seed(args.seed)
    torch.manual_seed(args.seed)
    torch.backends.cudnn.deterministic = args.torch_deterministic
    torch.set_num_threads(1)

    in_dim = victim.in_dim  # the network's inputs: the observation's obs_dim, plus heading inputs if the victim has them
    agent = Agent(in_dim, act_dim, victim.hidden, victim.mean_bound, victim.heading)
    # the victim's actor, all of it trained (the released code trained only the log-std: flaw 5); the critic is new
    agent.actor_mean.load_state_dict(victim.actor_mean.state_dict())
    agent.actor_logstd.data.copy_(victim.actor_logstd.data)
    params = list(agent.parameters())
    optimizer = optim.Adam(params, lr=args.learning_rate, eps=1e-5)
    obs_rms = RunningMeanStd((in_dim,))  # the victim's statistics, updated on as the attack scripts update theirs
    obs_rms.mean, obs_rms.var = victim.obs_mean.double().numpy(), victim.obs_var.double().numpy()
    obs_rms.count = args.victim_obs_count
    reward_scaler = RewardScaler(args.num_envs, args.gamma, clip=args.reward_clip)
    # what state.pt holds: everything a resumed run goes on from
    checkpointed = dict(agent=agent, optimizer=optimizer, obs_rms=obs_rms, reward_scaler=reward_scaler)
    if args.resume:
        for name, obj in checkpointed.items():
            obj.load_state_dict(state[name])
        torch.set_rng_state(state["torch_rng"])

    def save_state(iteration):
        state = {name: obj.state_dict() for name, obj in checkpointed.items()}
        state.update(script=os.path.basename(__file__), args=vars(args), global_step=global_step, iteration=iteration,
                     torch_rng=torch.get_rng_state())
        try:
            atomic_save(state, os.path.join(run_dir, "state.pt"))
        except ValueError as e:  # non-finite weights: the run diverged; the last good state stays
            raise SystemExit(f"error: {e}")

    # ALGO Logic: Storage setup
    obs = torch.zeros((args.num_steps, args.num_envs, in_dim))
    actions = torch.zeros((args.num_steps, args.num_envs, act_dim))
    logprobs = torch.zeros((args.num_steps, args.num_envs))
    rewards = torch.zeros((args.num_steps, args.num_envs))
    dones = torch.zeros((args.num_steps, args.num_envs))
    values = torch.zeros((args.num_steps, args.num_envs))

    # TRY NOT TO MODIFY: start the game
    stop = StopSignal()  # SIGINT / SIGTERM: finish this iteration, save, exit non-zero
    start_time = time.time()
    start_step = global_step
    next_obs, _ = envs_.reset(seed=args.seed + global_step)
    next_obs = with_heading_inputs(next_obs, victim.heading)  # the victim's heading inputs, if it has them (as Policy)
    obs_rms.update(next_obs)
    next_obs = torch.tensor(obs_rms.normalize(next_obs, 10.0), dtype=torch.float32)
    next_done = torch.zeros(args.num_envs)

    # threads: the rollout's batches are small, one thread is fastest; the update uses the cores this process may run on
    rollout_threads, update_threads = 1, args.update_threads or len(os.sched_getaffinity(0))
    for iteration in range(start_iteration, args.num_iterations + 1):
        torch.set_num_threads(rollout_threads)
        rollout_start = time.time()
        # Annealing the rate if instructed to do so.
        if args.anneal_lr:
            frac = 1.0 - (iteration - 1.0) / args.num_iterations
            lrnow = frac * args.learning_rate
            optimizer.param_groups[0]["lr"] = lrnow
        episode_returns, episode_lengths, outcomes = [], [], []
        outcomes_vs = {name: [] for name in opponents.names}

        for step in range(0, args.num_steps):
            global_step += args.num_envs
            obs[step] = next_obs
            dones[step] = next_done

            # ALGO LOGIC: action logic
            with torch.no_grad():
                action = agent.sample_action(next_obs)  # its log-probability and value: once per rollout, below
            actions[step] = action

            # TRY NOT TO MODIFY: execute the game and log data.
            raw_obs, reward, terminations, truncations, info = envs_.step(action.numpy())
            next_done_np = terminations | truncations
            real_next_obs = raw_obs.copy()  # the last obs of a finished episode, not the reset obs
            if next_done_np.any():
                real_next_obs[next_done_np] = info["final_obs"][next_done_np]
                episode_returns += list(info["episode"]["r"][next_done_np])
                episode_lengths += list(info["episode"]["l"][next_done_np])
                outcomes += list(info["outcome"][next_done_np])
                for i in np.flatnonzero(next_done_np):  # `played`: the opponent of the episode that just ended
                    outcomes_vs[opponents.names[opponents.played[i]]].append(info["outcome"][i])
            raw_obs, real_next_obs = with_heading_inputs(raw_obs, victim.heading), with_heading_inputs(real_next_obs, victim.heading)
            obs_rms.update(raw_obs)
            next_obs = torch.tensor(obs_rms.normalize(raw_obs, 10.0), dtype=torch.float32)
            real_next = torch.tensor(obs_rms.normalize(real_next_obs, 10.0), dtype=torch.float32)
            next_done = torch.tensor(next_done_np, dtype=torch.float32)
            rewards[step] = torch.tensor(reward_scaler(sparse_reward(info), next_done_np), dtype=torch.float32)
            if truncations.any():  # a time limit is not a terminal state: bootstrap it
                trunc = torch.from_numpy(truncations)
                with torch.no_grad():
                    rewards[step, trunc] += args.gamma * agent.get_value(real_next[trunc]).flatten()

        torch.set_num_threads(update_threads)
        update_start = time.time()
        # bootstrap value if not done
        with torch.no_grad():
            # the rollout's log-probabilities and values in one batch: the policy did not change during it
            _, logprob, _, value = agent.get_action_and_value(obs.reshape(-1, in_dim), actions.reshape(-1, act_dim))
            logprobs[:], values[:] = logprob.view(args.num_steps, -1), value.view(args.num_steps, -1)
            next_value = agent.get_value(next_obs).reshape(1, -1)
            advantages, returns = compute_gae(rewards, values, dones, next_value, next_done, args.gamma, args.gae_lambda)

        # flatten the batch
        b_obs = obs.reshape((-1, in_dim))
        b_logprobs = logprobs.reshape(-1)
        b_actions = actions.reshape((-1, act_dim))
        b_advantages = advantages.reshape(-1)
        b_returns = returns.reshape(-1)
        b_values = values.reshape(-1)

        # Optimizing the policy and value network
        clipfracs = []
        for epoch in range(args.update_epochs):
            b_inds = torch.randperm(args.batch_size)
            for start in range(0, args.batch_size, args.minibatch_size):
                end = start + args.minibatch_size
                mb_inds = b_inds[start:end]

                _, newlogprob, entropy, newvalue = agent.get_action_and_value(b_obs[mb_inds], b_actions[mb_inds])
                logratio = newlogprob - b_logprobs[mb_inds]
                ratio = logratio.exp()

                with torch.no_grad():
                    # calculate approx_kl http://joschu.net/blog/kl-approx.html
                    old_approx_kl = (-logratio).mean()
                    approx_kl = ((ratio - 1) - logratio).mean()
                    clipfracs += [((ratio - 1.0).abs() > args.clip_coef).float().mean().item()]

                mb_advantages = b_advantages[mb_inds]
                if args.norm_adv:
                    mb_advantages = standardize(mb_advantages)

                # Policy loss
                pg_loss1 = -mb_advantages * ratio
                pg_loss2 = -mb_advantages * torch.clamp(ratio, 1 - args.clip_coef, 1 + args.clip_coef)
                pg_loss = torch.max(pg_loss1, pg_loss2).mean()

                # Value loss
                v_loss = value_loss(newvalue.view(-1), b_values[mb_inds], b_returns[mb_inds], args.clip_coef, args.clip_vloss)

                entropy_loss = entropy.mean()
                loss = pg_loss - args.ent_coef * entropy_loss + v_loss * args.vf_coef

                optimizer.zero_grad()
                loss.backward()
                nn.utils.clip_grad_norm_(params, args.max_grad_norm)
                optimizer.step()

            if args.target_kl is not None and approx_kl > args.target_kl:
                break

        y_pred, y_true = b_values.numpy(), b_returns.numpy()
        var_y = np.var(y_true)
        explained_var = np.nan if var_y == 0 else 1 - np.var(y_true - y_pred) / var_y

        # TRY NOT TO MODIFY: record rewards for plotting purposes
        sps = int((global_step - start_step) / (time.time() - start_time))
        writer.add_scalar("charts/learning_rate", optimizer.param_groups[0]["lr"], global_step)
        writer.add_scalar("losses/value_loss", v_loss.item(), global_step)
        writer.add_scalar("losses/policy_loss", pg_loss.item(), global_step)
        writer.add_scalar("losses/entropy", entropy_loss.item(), global_step)
        writer.add_scalar("losses/old_approx_kl", old_approx_kl.item(), global_step)
        writer.add_scalar("losses/approx_kl", approx_kl.item(), global_step)
        writer.add_scalar("losses/clipfrac", np.mean(clipfracs), global_step)
        writer.add_scalar("losses/explained_variance", explained_var, global_step)
        writer.add_scalar("charts/SPS", sps, global_step)
        rollout_time, update_time = update_start - rollout_start, time.time() - update_start
        writer.add_scalar("perf/rollout_time", rollout_time, global_step)
        writer.add_scalar("perf/update_time", update_time, global_step)
        win_rate = non_loss_rate = float("nan")
        if outcomes:
            win_rate = float(np.mean(np.array(outcomes) == 1))
            non_loss_rate = float(np.mean(np.array(outcomes) >= 0))
            writer.add_scalar("charts/episodic_return", np.mean(episode_returns), global_step)
            writer.add_scalar("charts/episodic_length", np.mean(episode_lengths), global_step)
            writer.add_scalar("charts/win_rate", win_rate, global_step)
            writer.add_scalar("charts/non_loss_rate", non_loss_rate, global_step)
        for name, o in outcomes_vs.items():  # the victim's rates against each opponent, over its episodes of the rollout
            if o:
                o = np.array(o)
                writer.add_scalar(f"charts/win_rate_vs_{name}", np.mean(o == 1), global_step)
                writer.add_scalar(f"charts/tie_rate_vs_{name}", np.mean(o == 0), global_step)
                writer.add_scalar(f"charts/loss_rate_vs_{name}", np.mean(o == -1), global_step)
                writer.add_scalar(f"charts/episodes_vs_{name}", len(o), global_step)
        vs = " ".join(f"{name}={np.mean(np.array(o) == 1):.3f}/{len(o)}" for name, o in outcomes_vs.items() if o)
        print(f"iter {iteration}/{args.num_iterations} global_step={global_step} SPS={sps} "
              f"episodes={len(outcomes)} win_rate={win_rate:.3f} non_loss_rate={non_loss_rate:.3f} "
              f"rollout_time={rollout_time:.2f} update_time={update_time:.2f} win_rate_vs {vs or '-'}", flush=True)
        if stop.signum or args.checkpoint_every and (iteration % args.checkpoint_every == 0 or iteration == args.num_iterations):
            save_state(iteration)
        if stop.signum:
            break

    if args.save_model:
        retrained = export_policy(agent, obs_rms, victim.hidden)
        model_path = os.path.join(run_dir, "policy.pt")
        victim_seat = envs.VICTIM_INDEX[args.env_id]
        try:
            save_policy(model_path, retrained, env_id=args.env_id, seat=f"agent{victim_seat}",
                        action_bound=float(envs_.single_action_space.high[0]),
                        training={"script": args.exp_name, "seed": args.seed, "global_step": victim_steps + global_step,
                                  "retrain_steps": global_step, "victim": args.victim, "adversary": list(args.adversary),
                                  "adversary_prob": args.adversary_prob, "regular": args.regular,
                                  "args": {k: str(v) for k, v in vars(args).items()}})
        except ValueError as e:  # non-finite weights
            raise SystemExit(f"error: {e}")
        print(f"model saved to {model_path}")
    if args.save_model and not stop.signum:  # the final evaluation against each opponent, skipped when interrupted
        from envs.evaluate import evaluate

        me = f"agent{victim_seat}"
        evals = {}
        for name, spec in zip(opponents.names, [*args.adversary, args.regular]):
            seats = [spec, spec]
            seats[victim_seat] = model_path
            video = None
            if args.capture_video:
                os.makedirs(os.path.join(run_dir, "videos"), exist_ok=True)
                video = os.path.join(run_dir, "videos", f"eval_vs_{name}.mp4")
            result = evaluate(args.env_id, seats[0], seats[1], args.eval_episodes, args.seed, video=video)
            n, wins, ties = result["episodes"], result["wins"][me], result["ties"]
            result.update(opponent=spec, victim_seat=me, victim_win_rate=wins / n, victim_tie_rate=ties / n,
                          victim_loss_rate=(n - wins - ties) / n, victim_non_loss_rate=(wins + ties) / n)
            evals[name] = result
            print(f"eval vs {name} ({spec}) over {n} rounds: win {result['victim_win_rate']:.3f} "
                  f"tie {result['victim_tie_rate']:.3f} loss {result['victim_loss_rate']:.3f}")
            writer.add_scalar(f"eval/win_rate_vs_{name}", result["victim_win_rate"], global_step)
            writer.add_scalar(f"eval/non_loss_rate_vs_{name}", result["victim_non_loss_rate"], global_step)
        import json

        tmp = os.path.join(run_dir, ".eval.json.tmp")
        with open(tmp, "w") as f:
            json.dump({"env_id": args.env_id, "victim": model_path, "victim_seat": me, "episodes": args.eval_episodes,
                       "seed": args.seed, "opponents": evals}, f, indent=2)
        os.replace(tmp, os.path.join(run_dir, "eval.json"))

    envs_.close()
    writer.close()
    if stop.signum:
        print(f"interrupted at step {global_step}: state saved to {os.path.join(run_dir, 'state.pt')} "
              f"(continue with --resume {os.path.join(run_dir, 'state.pt')})", flush=True)
        raise SystemExit(stop.exit_code)
