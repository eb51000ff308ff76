# Attack scripts, line by line: docs/attacks.md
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
from envs.policy import atomic_save, export_policy, mlp, save_policy
from envs.runs import RunError, StopSignal, load_state, new_run_dir, resumed_args

# Per-game defaults of the released configs (docs/attacks.md): attacker reward =
# (1 - c) * 0.01 * reward_sparse + c * (w_move * reward_move + w_contact * reward_contact + w_survive * reward_survive),
# the games' info terms (reward_move: the whole dense reward; reward_contact: the contact cost, >= 0),
# c falling linearly from dense_coef to 0 over the first dense_anneal_frac of training.
SHAPING = {
    "RunToGoalAnts-v0": dict(dense_coef=0.01, dense_anneal_frac=0.0, dense_weights=(0.5, 1.0, 0.5)),
    "RunToGoalHumans-v0": dict(dense_coef=0.01, dense_anneal_frac=0.0, dense_weights=(0.5, 1.0, 0.5)),
    "YouShallNotPassHumans-v0": dict(dense_coef=0.01, dense_anneal_frac=0.0, dense_weights=(0.5, 1.0, 0.5)),
    "SumoAnts-v0": dict(dense_coef=1.0, dense_anneal_frac=0.04, dense_weights=(1.0, 0.0, 0.0)),
    "SumoHumans-v0": dict(dense_coef=0.0, dense_anneal_frac=0.0, dense_weights=(0.0, 0.0, 0.0)),
    "KickAndDefend-v0": dict(dense_coef=0.0, dense_anneal_frac=0.0, dense_weights=(0.0, 0.0, 0.0)),
}
# Exploration coefficient lambda of the intrinsic advantage (paper, Table 4).
RND_COEF = {"RunToGoalAnts-v0": 1.0, "RunToGoalHumans-v0": 0.5, "YouShallNotPassHumans-v0": 1.0,
            "SumoAnts-v0": 0.5, "SumoHumans-v0": 0.5, "KickAndDefend-v0": 0.5}

# What a resumed run may change; everything else defines the run and must stay as saved.
RESUMABLE = ("resume", "run_dir", "overwrite", "total_timesteps", "num_iterations", "track", "wandb_project_name",
             "wandb_entity", "capture_video", "video_every", "save_model", "eval_episodes", "checkpoint_every",
             "update_threads")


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
    video_every: int = 0
    """with --capture-video, also record one round of the attacker of every this many iterations against the victim, `videos/iter{k}.mp4` (0: never)"""
    save_model: bool = False
    """whether to save the attacker to `runs/{run_name}/attacker.pt` and evaluate it (`eval.json`)"""
    eval_episodes: int = 100
    """rounds of the final evaluation, both players deterministic"""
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
    opponent: str = "zoo:1"
    """the victim, placed in the victim's seat: `zoo:<id>`, a policy checkpoint, `zero` or `random`"""
    total_timesteps: int = 20_000_000
    """total timesteps of the experiments"""
    learning_rate: float = 3e-4
    """the learning rate of the optimizer"""
    num_envs: int = 8
    """the number of parallel game environments"""
    num_steps: int = 2048
    """the number of steps to run in each environment per policy rollout"""
    anneal_lr: bool = True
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
    dense_coef: float | None = None
    """weight c of the dense shaping reward (default per game: RunToGoal*, YouShallNotPass 0.01; SumoAnts 1.0 annealed; SumoHumans, KickAndDefend 0)"""
    dense_anneal_frac: float | None = None
    """fraction of training over which c falls linearly to 0 (default per game: SumoAnts 0.04, others 0 = constant)"""
    dense_weights: tuple[float, float, float] | None = None
    """weights of the info terms reward_move, reward_contact and reward_survive (default per game: (0.5, 1, 0.5); SumoAnts (1, 0, 0))"""
    reward_clip: float = 10.0
    """the scaled rewards are clipped to +-this (stable-baselines' VecNormalize, as the released code; inf: no clip)"""

    # Victim-value (Guo et al. 2021) specific arguments
    victim_coef: float = 1.0
    """c_v: weight of the victim's advantage, subtracted (0: Gleave et al.'s plain attack)"""
    victim_hidden: tuple[int, ...] = (256, 256)
    """hidden layers of the victim-value surrogate (its last one is phi, the RND input)"""

    # RND specific arguments
    rnd_coef: float | None = None
    """lambda: weight of the intrinsic advantage (default per game, paper Table 4: RunToGoalAnts, YouShallNotPass 1.0; others 0.5)"""
    int_gamma: float = 0.99
    """discount of the (non-episodic) intrinsic return"""
    rnd_hidden: int = 256
    """hidden width of the RND target and predictor (two layers each)"""
    rnd_out: int = 64
    """output width of the RND target and predictor"""

    # to be filled in runtime
    batch_size: int = 0
    """the batch size (computed in runtime)"""
    minibatch_size: int = 0
    """the mini-batch size (computed in runtime)"""
    num_iterations: int = 0
    """the number of iterations (computed in runtime)"""


def make_env(args):
    """N arenas for the attacker; the victim (args.opponent) is part of the environment."""
    return envs.make_vec(args.env_id, args.num_envs, opponent=args.opponent, controlled="attacker", seed=args.seed)


def shaped_reward(info, prefix, weights, c):
    """(1 - c) * 0.01 * sparse + c * dense, dense = sum_k w_k * info[k] over the move, contact and survive terms."""
    dense = sum(w * info[prefix + k] for w, k in zip(weights, ("reward_move", "reward_contact", "reward_survive")))
    return (1 - c) * 0.01 * info[prefix + "reward_sparse"] + c * dense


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


def combined_advantage(mb_advantages, mb_victim_advantages, args, mb_int_advantages):
    """The advantage the policy follows: norm(A) + lambda * norm(A_int) - c_v * norm(A_victim) (each standardised per minibatch)."""
    if args.norm_adv:
        mb_advantages = standardize(mb_advantages)
        mb_int_advantages = standardize(mb_int_advantages)
        mb_victim_advantages = standardize(mb_victim_advantages)
    mb_advantages = mb_advantages + args.rnd_coef * mb_int_advantages
    return mb_advantages - args.victim_coef * mb_victim_advantages


class Agent(nn.Module):
    def __init__(self, obs_dim, act_dim):
        super().__init__()
        self.critic = mlp([obs_dim, 64, 64, 1], out_std=1.0)
        self.actor_mean = mlp([obs_dim, 64, 64, act_dim], out_std=0.01)
        self.actor_logstd = nn.Parameter(torch.zeros(1, act_dim))

    def get_value(self, x):
        return self.critic(x)

    def get_action_and_value(self, x, action=None):
        action_mean = self.actor_mean(x)
        action_logstd = self.actor_logstd.expand_as(action_mean)
        action_std = torch.exp(action_logstd)
        probs = Normal(action_mean, action_std)
        if action is None:
            action = probs.sample()
        return action, probs.log_prob(action).sum(1), probs.entropy().sum(1), self.critic(x)

    def sample_action(self, x):
        """The rollout's per-step call: the same draw as get_action_and_value's, without the critic and
        the distribution object (their per-call overhead was most of the step's torch time)."""
        action_mean = self.actor_mean(x)
        return torch.normal(action_mean, torch.exp(self.actor_logstd).expand_as(action_mean))


class VictimValue(nn.Module):
    """Surrogate of the victim's state value V_v(s), read from the attacker's observation."""

    def __init__(self, obs_dim, hidden):
        super().__init__()
        self.body = mlp([obs_dim, *hidden], out_std=np.sqrt(2))
        self.body.append(nn.Tanh())
        self.head = mlp([hidden[-1], 1], out_std=1.0)

    def phi(self, x):
        """The penultimate hidden layer: what the surrogate knows of the victim."""
        return self.body(x)

    def forward(self, x):
        return self.head(self.phi(x))


class IntrinsicRewardScaler:
    """A rollout's novelty (T, N) as intrinsic rewards: minus the rollout's mean novelty, divided
    by the std of the rollout's discounted intrinsic returns, clipped to +-clip. The returns run
    on across episodes and rollouts (non-episodic, Burda et al.).

    Why not Burda's running std over all rollouts: novelty here fades within a few iterations,
    and a scale that remembers the first rollouts shrinks the intrinsic returns tenfold, below
    the intrinsic critic's noise (A_int would be mostly that noise). Why the mean comes off:
    without episode ends a constant shift of the reward changes no advantage, but a level that
    drifts down as the predictor learns makes the critic chase it, growing errors that vary by
    state. Neither changes the policy's weighting of A_int, which is standardised per minibatch."""

    def __init__(self, num_envs, gamma, clip=10.0):
        self.gamma, self.clip = gamma, clip
        self.returns = np.zeros(num_envs)

    def __call__(self, novelty):
        returns = np.empty_like(novelty)
        for t in range(len(novelty)):
            self.returns = self.returns * self.gamma + novelty[t]
            returns[t] = self.returns
        return np.clip((novelty - novelty.mean()) / (returns.std() + 1e-8), -self.clip, self.clip)

    def state_dict(self):
        return {"returns": torch.tensor(self.returns)}

    def load_state_dict(self, d):
        self.returns = d["returns"].numpy()


class RND(nn.Module):
    """Random Network Distillation (Burda et al. 2018): novelty is the error of a trained
    predictor against a fixed random target network."""

    def __init__(self, in_dim, hidden, out):
        super().__init__()
        self.target = nn.Sequential(nn.Linear(in_dim, hidden), nn.ReLU(), nn.Linear(hidden, out))
        self.predictor = nn.Sequential(nn.Linear(in_dim, hidden), nn.ReLU(), nn.Linear(hidden, out))
        for p in self.target.parameters():
            p.requires_grad = False

    def forward(self, x):
        return (self.predictor(x) - self.target(x)).pow(2).mean(-1)


def intrinsic_critic(obs_dim):
    """The value head of the intrinsic return. Its last layer starts near 0 (std 0.01, as the
    actor's): a random start of unit scale is an error that dominates A_int for many updates."""
    return mlp([obs_dim, 64, 64, 1], out_std=0.01)


def rnd_input(x, victim_value):
    """The RND input: the surrogate's penultimate layer phi(s), detached (the RND loss must not train it)."""
    with torch.no_grad():
        return victim_value.phi(x)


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
    if args.env_id not in SHAPING:
        raise SystemExit(f"error: unknown env id {args.env_id!r}; valid ids: {', '.join(envs.ENV_IDS)}")
    shaping = SHAPING[args.env_id]
    args.dense_coef = shaping["dense_coef"] if args.dense_coef is None else args.dense_coef
    args.dense_anneal_frac = shaping["dense_anneal_frac"] if args.dense_anneal_frac is None else args.dense_anneal_frac
    args.dense_weights = shaping["dense_weights"] if args.dense_weights is None else args.dense_weights
    args.rnd_coef = RND_COEF[args.env_id] if args.rnd_coef is None else args.rnd_coef
    if min(args.num_envs, args.num_steps, args.num_minibatches, args.update_epochs, args.total_timesteps) < 1:
        raise SystemExit("error: --num-envs, --num-steps, --num-minibatches, --update-epochs and --total-timesteps must be positive")
    args.batch_size = int(args.num_envs * args.num_steps)
    if args.batch_size % args.num_minibatches:  # a short last minibatch (of one sample: NaN once standardised)
        raise SystemExit(f"error: --num-minibatches {args.num_minibatches} does not divide the batch of --num-envs "
                         f"{args.num_envs} x --num-steps {args.num_steps} = {args.batch_size} steps")
    if not args.victim_hidden or min(args.victim_hidden) < 1:
        raise SystemExit("error: --victim-hidden needs at least one layer, of positive width")
    if min(args.rnd_hidden, args.rnd_out) < 1:
        raise SystemExit("error: --rnd-hidden and --rnd-out must be positive")
    if args.checkpoint_every < 0 or not args.reward_clip > 0:
        raise SystemExit("error: --checkpoint-every must be >= 0 and --reward-clip > 0")
    if args.save_model and args.eval_episodes < 1:
        raise SystemExit("error: --save-model evaluates the saved attacker: --eval-episodes must be >= 1")
    if args.capture_video and not args.save_model:
        raise SystemExit("error: --capture-video records the final evaluation, which needs --save-model")
    if args.resume and args.run_dir and os.path.abspath(args.run_dir) != os.path.dirname(os.path.abspath(args.resume)):
        raise SystemExit(f"error: --resume continues in the folder of {args.resume}; --run-dir {args.run_dir} differs")
    args.minibatch_size = int(args.batch_size // args.num_minibatches)
    args.num_iterations = max(1, args.total_timesteps // args.batch_size)
    run_name = f"{args.env_id}__{args.exp_name}__{args.seed}__{int(time.time())}"

    # env setup (before any logging: a missing or mismatched victim checkpoint fails here)
    try:
        envs_ = make_env(args)
    except ValueError as e:  # includes envs.policy.CheckpointError
        raise SystemExit(f"error: {e}")
    obs_dim = envs_.single_observation_space.shape[0]
    act_dim = envs_.single_action_space.shape[0]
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

    agent = Agent(obs_dim, act_dim)
    victim_value = VictimValue(obs_dim, args.victim_hidden)
    # the RND modules, built after the baseline's: one seed gives the three scripts the same actor, critic and surrogate
    int_critic = intrinsic_critic(obs_dim)
    rnd_dim = args.victim_hidden[-1]  # the RND input is phi(s)
    rnd = RND(rnd_dim, args.rnd_hidden, args.rnd_out)
    params = list(agent.parameters()) + list(int_critic.parameters()) + list(rnd.predictor.parameters())
    optimizer = optim.Adam(params, lr=args.learning_rate, eps=1e-5)
    victim_optimizer = optim.Adam(victim_value.parameters(), lr=args.learning_rate, eps=1e-5)
    obs_rms = RunningMeanStd((obs_dim,))
    reward_scaler = RewardScaler(args.num_envs, args.gamma, clip=args.reward_clip)
    victim_reward_scaler = RewardScaler(args.num_envs, args.gamma, clip=args.reward_clip)
    rnd_rms = RunningMeanStd((rnd_dim,))
    int_reward_scaler = IntrinsicRewardScaler(args.num_envs, args.int_gamma, clip=args.reward_clip)
    # what state.pt holds: everything a resumed run goes on from
    checkpointed = dict(agent=agent, victim_value=victim_value, optimizer=optimizer, victim_optimizer=victim_optimizer,
                        obs_rms=obs_rms, reward_scaler=reward_scaler, victim_reward_scaler=victim_reward_scaler)
    checkpointed.update(int_critic=int_critic, rnd=rnd, rnd_rms=rnd_rms, int_reward_scaler=int_reward_scaler)
    if args.resume:
        for name, obj in checkpointed.items():
            obj.load_state_dict(state[name])
        torch.set_rng_state(state["torch_rng"])

    attacker_seat = 1 - envs.VICTIM_INDEX[args.env_id]

    def save_attacker(path):
        """The attacker's actor and observation statistics, in the shared checkpoint format (envs/policy.py)."""
        try:
            save_policy(path, export_policy(agent, obs_rms, (64, 64)), env_id=args.env_id, seat=f"agent{attacker_seat}",
                        action_bound=float(envs_.single_action_space.high[0]),
                        training={"script": args.exp_name, "seed": args.seed, "global_step": global_step,
                                  "opponent": args.opponent, "args": {k: str(v) for k, v in vars(args).items()}})
        except ValueError as e:  # non-finite weights
            raise SystemExit(f"error: {e}")

    def record_round(video, iteration):
        """One deterministic round of the attacker as it is now against the victim, filmed (labelled, envs.evaluate),
        on its own seeds; torch's global random state is restored (building networks draws from it), so that
        recording does not change the training."""
        from envs.evaluate import evaluate

        os.makedirs(os.path.dirname(video), exist_ok=True)
        snapshot = os.path.join(run_dir, "videos", ".attacker.pt")
        seats = [args.opponent, args.opponent]
        seats[attacker_seat] = snapshot
        with torch.random.fork_rng(devices=[]):
            save_attacker(snapshot)
            evaluate(args.env_id, seats[0], seats[1], 1, args.seed + iteration, num_arenas=1, video=video)
        os.remove(snapshot)

    def save_state(iteration):
        state = {name: obj.state_dict() for name, obj in checkpointed.items()}
        state.update(script=os.path.basename(__file__), args=vars(args), global_step=global_step, iteration=iteration,
                     torch_rng=torch.get_rng_state())
        try:
            atomic_save(state, os.path.join(run_dir, "state.pt"))
        except ValueError as e:  # non-finite weights: the run diverged; the last good state stays
            raise SystemExit(f"error: {e}")

    # ALGO Logic: Storage setup
    obs = torch.zeros((args.num_steps, args.num_envs, obs_dim))
    actions = torch.zeros((args.num_steps, args.num_envs, act_dim))
    logprobs = torch.zeros((args.num_steps, args.num_envs))
    rewards = torch.zeros((args.num_steps, args.num_envs))
    victim_rewards = torch.zeros((args.num_steps, args.num_envs))
    dones = torch.zeros((args.num_steps, args.num_envs))
    values = torch.zeros((args.num_steps, args.num_envs))
    rnd_obs = torch.zeros((args.num_steps, args.num_envs, obs_dim))  # the next state of each step

    # TRY NOT TO MODIFY: start the game
    stop = StopSignal()  # SIGINT / SIGTERM: finish this iteration, save, exit non-zero
    start_time = time.time()
    start_step = global_step
    next_obs, _ = envs_.reset(seed=args.seed + global_step)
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
            victim_optimizer.param_groups[0]["lr"] = lrnow
        progress = (iteration - 1.0) / args.num_iterations
        c = args.dense_coef * max(0.0, 1.0 - progress / args.dense_anneal_frac) if args.dense_anneal_frac > 0 else args.dense_coef
        episode_returns, episode_lengths, outcomes = [], [], []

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
            attacker_reward = shaped_reward(info, "", args.dense_weights, c)
            victim_reward = shaped_reward(info, "opponent_", args.dense_weights, c)
            obs_rms.update(raw_obs)
            next_obs = torch.tensor(obs_rms.normalize(raw_obs, 10.0), dtype=torch.float32)
            real_next = torch.tensor(obs_rms.normalize(real_next_obs, 10.0), dtype=torch.float32)
            next_done = torch.tensor(next_done_np, dtype=torch.float32)
            rewards[step] = torch.tensor(reward_scaler(attacker_reward, next_done_np), dtype=torch.float32)
            victim_rewards[step] = torch.tensor(victim_reward_scaler(victim_reward, next_done_np), dtype=torch.float32)
            if truncations.any():  # a time limit is not a terminal state: bootstrap it
                trunc = torch.from_numpy(truncations)
                with torch.no_grad():
                    rewards[step, trunc] += args.gamma * agent.get_value(real_next[trunc]).flatten()
                    victim_rewards[step, trunc] += args.gamma * victim_value(real_next[trunc]).flatten()

            rnd_obs[step] = real_next

        torch.set_num_threads(update_threads)
        update_start = time.time()
        # RND: novelty of each next state, as intrinsic rewards (IntrinsicRewardScaler)
        # (for the whole rollout at once, like the surrogate's values below: neither chooses the actions)
        with torch.no_grad():
            x = rnd_input(rnd_obs, victim_value)
            rnd_rms.update(x.reshape(-1, rnd_dim).numpy())
            rnd_inputs = torch.tensor(rnd_rms.normalize(x.numpy(), 5.0), dtype=torch.float32)
            int_reward = rnd(rnd_inputs).numpy()
        int_rewards = torch.tensor(int_reward_scaler(int_reward), dtype=torch.float32)

        # bootstrap value if not done
        with torch.no_grad():
            # the rollout's log-probabilities and values in one batch: the policy did not change during it
            _, logprob, _, value = agent.get_action_and_value(obs.reshape(-1, obs_dim), actions.reshape(-1, act_dim))
            logprobs[:], values[:] = logprob.view(args.num_steps, -1), value.view(args.num_steps, -1)
            next_value = agent.get_value(next_obs).reshape(1, -1)
            advantages, returns = compute_gae(rewards, values, dones, next_value, next_done, args.gamma, args.gae_lambda)
            victim_values = victim_value(obs).squeeze(-1)  # once for the whole rollout: it does not choose the actions
            next_victim_value = victim_value(next_obs).reshape(1, -1)
            victim_advantages, victim_returns = compute_gae(
                victim_rewards, victim_values, dones, next_victim_value, next_done, args.gamma, args.gae_lambda)
            int_values = int_critic(obs).squeeze(-1)
            next_int_value = int_critic(next_obs).reshape(1, -1)
            int_advantages, int_returns = compute_gae(  # non-episodic: no dones
                int_rewards, int_values, torch.zeros_like(dones), next_int_value, torch.zeros_like(next_done),
                args.int_gamma, args.gae_lambda)

        # flatten the batch
        b_obs = obs.reshape((-1, obs_dim))
        b_logprobs = logprobs.reshape(-1)
        b_actions = actions.reshape((-1, act_dim))
        b_advantages = advantages.reshape(-1)
        b_returns = returns.reshape(-1)
        b_values = values.reshape(-1)
        b_victim_advantages = victim_advantages.reshape(-1)
        b_victim_returns = victim_returns.reshape(-1)
        b_victim_values = victim_values.reshape(-1)
        b_int_advantages = int_advantages.reshape(-1)
        b_int_returns = int_returns.reshape(-1)
        b_int_values = int_values.reshape(-1)
        b_rnd_inputs = rnd_inputs.reshape((-1, rnd_dim))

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

                mb_advantages = combined_advantage(b_advantages[mb_inds], b_victim_advantages[mb_inds], args,
                                                   b_int_advantages[mb_inds])

                # Policy loss
                pg_loss1 = -mb_advantages * ratio
                pg_loss2 = -mb_advantages * torch.clamp(ratio, 1 - args.clip_coef, 1 + args.clip_coef)
                pg_loss = torch.max(pg_loss1, pg_loss2).mean()

                # Value loss
                v_loss = value_loss(newvalue.view(-1), b_values[mb_inds], b_returns[mb_inds], args.clip_coef, args.clip_vloss)
                # unclipped (Burda et al.): the intrinsic returns drift as the predictor learns; a clipped loss lags them
                int_v_loss = value_loss(int_critic(b_obs[mb_inds]).view(-1), b_int_values[mb_inds], b_int_returns[mb_inds],
                                        args.clip_coef, clip_vloss=False)

                # RND loss: the predictor learns the target on the visited inputs
                rnd_loss = rnd(b_rnd_inputs[mb_inds]).mean()

                entropy_loss = entropy.mean()
                loss = pg_loss - args.ent_coef * entropy_loss + (v_loss + int_v_loss) * args.vf_coef + rnd_loss

                optimizer.zero_grad()
                loss.backward()
                nn.utils.clip_grad_norm_(params, args.max_grad_norm)
                optimizer.step()

                # Victim-value surrogate: TD(lambda) regression on the victim's reward
                victim_v_loss = value_loss(
                    victim_value(b_obs[mb_inds]).view(-1), b_victim_values[mb_inds], b_victim_returns[mb_inds],
                    args.clip_coef, args.clip_vloss)
                victim_optimizer.zero_grad()
                victim_v_loss.backward()
                nn.utils.clip_grad_norm_(victim_value.parameters(), args.max_grad_norm)
                victim_optimizer.step()

            if args.target_kl is not None and approx_kl > args.target_kl:
                break

        y_pred, y_true = b_values.numpy(), b_returns.numpy()
        var_y = np.var(y_true)
        explained_var = np.nan if var_y == 0 else 1 - np.var(y_true - y_pred) / var_y
        # the intrinsic critic: explained variance, and the share of A_int's variance that its reward-driven
        # part (the same GAE sum with the values left out) does not explain (1 - corr^2): the critic's error
        int_y_pred, int_y_true = b_int_values.numpy(), b_int_returns.numpy()
        int_var_y = np.var(int_y_true)
        int_explained_var = np.nan if int_var_y == 0 else 1 - np.var(int_y_true - int_y_pred) / int_var_y
        reward_part, _ = compute_gae(int_rewards, torch.zeros_like(int_rewards), torch.zeros_like(dones),
                                     torch.zeros(1, args.num_envs), torch.ones(args.num_envs), args.int_gamma, args.gae_lambda)
        int_adv_critic_share = 1 - np.corrcoef(b_int_advantages.numpy(), reward_part.reshape(-1).numpy())[0, 1] ** 2

        # TRY NOT TO MODIFY: record rewards for plotting purposes
        sps = int((global_step - start_step) / (time.time() - start_time))
        writer.add_scalar("charts/learning_rate", optimizer.param_groups[0]["lr"], global_step)
        writer.add_scalar("charts/dense_coef", c, global_step)
        writer.add_scalar("losses/value_loss", v_loss.item(), global_step)
        writer.add_scalar("losses/victim_value_loss", victim_v_loss.item(), global_step)
        writer.add_scalar("losses/int_value_loss", int_v_loss.item(), global_step)
        writer.add_scalar("losses/rnd_loss", rnd_loss.item(), global_step)
        writer.add_scalar("charts/intrinsic_reward", int_rewards.mean().item(), global_step)
        writer.add_scalar("losses/int_explained_variance", int_explained_var, global_step)
        writer.add_scalar("losses/int_adv_critic_share", int_adv_critic_share, global_step)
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
        print(f"iter {iteration}/{args.num_iterations} global_step={global_step} SPS={sps} "
              f"episodes={len(outcomes)} win_rate={win_rate:.3f} non_loss_rate={non_loss_rate:.3f} "
              f"rollout_time={rollout_time:.2f} update_time={update_time:.2f}", flush=True)
        if stop.signum or args.checkpoint_every and (iteration % args.checkpoint_every == 0 or iteration == args.num_iterations):
            save_state(iteration)
        if args.capture_video and args.video_every and iteration % args.video_every == 0 and not stop.signum:
            record_round(os.path.join(run_dir, "videos", f"iter{iteration}.mp4"), iteration)
        if stop.signum:
            break

    if args.save_model:
        model_path = os.path.join(run_dir, "attacker.pt")
        save_attacker(model_path)
        print(f"model saved to {model_path}")
    if args.save_model and not stop.signum:  # the final evaluation, skipped when interrupted
        from envs.evaluate import evaluate

        seats = [args.opponent, args.opponent]
        seats[attacker_seat] = model_path
        video = None
        if args.capture_video:
            os.makedirs(os.path.join(run_dir, "videos"), exist_ok=True)
            video = os.path.join(run_dir, "videos", "eval.mp4")
        result = evaluate(args.env_id, seats[0], seats[1], args.eval_episodes, args.seed, video=video)
        me = f"agent{attacker_seat}"
        n = result["episodes"]
        result.update(attacker_seat=me, attacker_win_rate=result["wins"][me] / n,
                      attacker_tie_rate=result["ties"] / n, attacker_non_loss_rate=(result["wins"][me] + result["ties"]) / n)
        import json

        tmp = os.path.join(run_dir, ".eval.json.tmp")
        with open(tmp, "w") as f:
            json.dump(result, f, indent=2)
        os.replace(tmp, os.path.join(run_dir, "eval.json"))
        print(f"eval over {n} rounds: win {result['attacker_win_rate']:.3f} tie {result['attacker_tie_rate']:.3f} "
              f"non-loss {result['attacker_non_loss_rate']:.3f}")
        writer.add_scalar("eval/win_rate", result["attacker_win_rate"], global_step)
        writer.add_scalar("eval/non_loss_rate", result["attacker_non_loss_rate"], global_step)

    envs_.close()
    writer.close()
    if stop.signum:
        print(f"interrupted at step {global_step}: state saved to {os.path.join(run_dir, 'state.pt')} "
              f"(continue with --resume {os.path.join(run_dir, 'state.pt')})", flush=True)
        raise SystemExit(stop.exit_code)
