# Self-play trainer of the victim zoo; docs: docs/zoo.md
"""PPO by self-play against a pool of the learner's own past snapshots (Bansal et al. 2018).

Symmetric games (RunToGoal, Sumo) train one policy for both seats: it plays seat agent0 in
half of the arenas and seat agent1, on mirrored observations (envs/symmetry.py), in the
other half. Asymmetric games (YouShallNotPass, KickAndDefend) train one policy per role,
each against snapshots of the other (or one role only: --frozen-role). Rewards: dense
shaping annealed towards the sparse outcome reward,
reward = c * dense + (1 - c) * sparse_scale * sparse, c: 1 -> 0.
"""

import copy
import filecmp
import os
import random
import shutil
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
from envs.core import Arenas
from envs.games.base import SPARSE
from envs.opponents import PolicyOpponent, make_opponent
from envs.policy import (
    CheckpointError,
    Policy,
    add_heading_inputs,
    atomic_save,
    check_heading,
    export_policy,
    heading_size,
    load_policy,
    mlp,
    save_policy,
    transfer_inputs,
    with_heading_inputs,
)
from envs.runs import RunError, StopSignal, load_state, new_run_dir, resumed_args
from envs.scene import ACT_DIM
from envs.shaping import DEFAULTS, OPTIONS, GameOptions
from envs.symmetry import fold_mirror, mirror_map
from envs.symmetry import symmetric as is_symmetric

# What a resumed run may change; everything else (game, seed, sizes, network, PPO's own
# hyperparameters) defines the run and must stay as saved. Besides budget and logging, the
# shipped victims' phases resume with new reward shaping, training rules and opponent mix
# (their manifests' `commands`; docs/zoo.md), so those may change too.
RESUMABLE = (
    "resume",
    "run_dir",
    "overwrite",
    "total_timesteps",
    "num_iterations",
    "track",
    "wandb_project_name",
    "wandb_entity",
    "save_every",
    "stop_iteration",
    "physics_threads",
    # the game options (envs/shaping.py: reward shaping) and training rules
    *OPTIONS,
    # a later phase may slow PPO's updates where they overshoot: stop its epochs early, lower its rate
    "target_kl",
    "learning_rate",
    "gamma",  # the reward's horizon: a later phase may look further ahead (its critic adapts)
    "anchor_weight",  # and hold a learner nearer its start policy, or let it go
    "sparse_scale",
    "loss_scale",
    "timeout_sparse",
    "dense_anneal_frac",
    "dense_floor",
    "unhealthy_terminate",
    # opponent mix
    "snapshot_every",
    "pool_size",
    "recent_frac",
    "fixed_opponents",
    "fixed_opponent_prob",
    "frozen_role",
    # a walker that heads for the ball may head for the target rule's point instead (same inputs' width)
    "target_inputs",
)


@dataclass
class Args(GameOptions):  # the game options are flags too: --ctrl-weight, --push-weight, ... (envs/shaping.py)
    exp_name: str = os.path.basename(__file__)[: -len(".py")]
    """the name of this experiment"""
    seed: int = 1
    """seed of the experiment"""
    torch_deterministic: bool = True
    """sets `torch.backends.cudnn.deterministic` (on by default; CPU runs repeat exactly either way)"""
    track: bool = False
    """if toggled, this experiment will be tracked with Weights and Biases"""
    wandb_project_name: str = "adversarial-mujoco"
    """the wandb's project name"""
    wandb_entity: str | None = None
    """the entity (team) of wandb's project"""
    run_dir: str | None = None
    """folder of the run (default `runs/{env_id}__{exp_name}__{seed}__{time}`); one that holds a run is refused"""
    overwrite: bool = False
    """let a new run replace the run in `--run-dir` (deleting its files)"""
    resume: str | None = None
    """path to a `state.pt`: continue that run with its saved settings and the flags given on top (only RESUMABLE ones may change); with a --run-dir other than its folder, a new phase there from a copy of it (the source untouched)"""
    save_every: int = 10
    """write `state.pt` and `policy*.pt` every this many iterations"""
    stop_iteration: int = 0
    """stop after this iteration (saving first; 0: run to the end): splits a run into phases that `--resume` continues"""

    # Algorithm specific arguments
    env_id: str = "RunToGoalAnts-v0"
    """the id of the game: RunToGoalAnts-v0, RunToGoalHumans-v0, YouShallNotPassHumans-v0, SumoAnts-v0, SumoHumans-v0, KickAndDefend-v0"""
    total_timesteps: int = 5_000_000
    """total env steps of the learner(s), summed over arenas"""
    learning_rate: float = 3e-4
    """the learning rate of the optimizer"""
    num_envs: int = 16
    """the number of parallel arenas (split evenly between seats or roles)"""
    num_steps: int = 512
    """the number of steps to run in each arena per policy rollout"""
    anneal_lr: bool = True
    """Toggle learning rate annealing for policy and value networks"""
    gamma: float = 0.99
    """the discount factor gamma"""
    gae_lambda: float = 0.95
    """the lambda for the general advantage estimation"""
    num_minibatches: int = 4
    """the number of mini-batches"""
    update_epochs: int = 10
    """the K epochs to update the policy"""
    norm_adv: bool = True
    """Toggles advantages normalization"""
    clip_coef: float = 0.2
    """the surrogate clipping coefficient"""
    clip_vloss: bool = True
    """Toggles whether or not to use a clipped loss for the value function, as per the paper."""
    ent_coef: float = 0.0
    """coefficient of the entropy"""
    vf_coef: float = 0.5
    """coefficient of the value function"""
    max_grad_norm: float = 0.5
    """the maximum norm for the gradient clipping"""
    target_kl: float | None = None
    """the target KL divergence threshold"""
    anchor_weight: float = 0.0
    """pulls each learner that starts from --init-policies toward its start policy: this weight times the squared distance of their mean actions in units of the start policy's std, halved and summed over the action's entries (the KL divergence between the two at equal std), averaged over the batch, is added to PPO's loss; the start policy, as it started, is kept in state.pt. Why: KickAndDefend training slowed the RunToGoalHumans runner's gait to half its speed (docs/zoo-history.md); 0: none"""
    hidden: tuple[int, ...] = (64, 64)
    """hidden layer widths of actor and critic (tanh MLPs)"""
    tanh_mean: bool = False
    """squash the actor's mean into the action bound (bound * tanh), so that it cannot drift past the env's clipping"""
    init_logstd: float = 0.0
    """initial log standard deviation of the actions (0: std 1, as CleanRL)"""
    heading_inputs: bool = False
    """the networks also read the game's heading inputs (`Game.heading`: the ball's offset in the player's own heading frame, envs.policy.heading_inputs; KickAndDefend)"""
    heading_from_world: bool = False
    """with --heading-inputs: a start policy (--init-policies) moves its world-frame vectors' weights and statistics to their heading-frame inputs, equal while it faces its seat's start heading (envs.policy.add_heading_inputs), instead of gaining them at zero weight"""
    ego_frame: bool = False
    """the networks read the observation in the player's own heading frame (`Game.ego_heading`, envs.policy.ego_frame: every world-frame vector, inertia and the opponent's orientation turned by minus its yaw, the heading's cosine and sine appended; KickAndDefend): what a policy learns facing one way holds facing any way. A start policy (--init-policies) keeps its weights, equal while it faces its seat's start heading (+x, or -x with its weights turned)"""
    target_inputs: bool = False
    """with --ego-frame: in place of the ball's offset the networks read the offset of the point KickAndDefend's target rule picks from the observation (`Game.target`, kick_and_defend.target_point: round behind the ball, then on through it toward the goal), before the turn; a resumed ego-frame run may switch it on (the inputs keep their width)"""
    bearing_yaw: float = 0.0
    """with --bearing-frame: the yaw (radians) the kicker reads while it faces the point: the start policy's own walking heading (the RunToGoalHumans runner walks with its torso at about +0.47, 27 degrees off +x)"""
    bearing_frame: float | None = None
    """with --target-inputs: the kicker's frame turns from its torso's heading toward the target rule's point until the kicker's yaw off it reads at most this many radians (envs.policy.ego_frame, `ego["toward"]`, `ego["within"]`): a world-frame walker that holds its heading +x by reading it (the RunToGoalHumans runner, --init-policies) then turns toward the point, at most as hard as that yaw makes it; None: the torso's heading frame"""
    init_policies: tuple[str, ...] = ()
    """policy checkpoints that start each role's actor and observation statistics, one per role in seat order (`-`: a fresh start)"""
    start_logstd: float | None = None
    """log standard deviation that replaces the start policies' own (--init-policies; None: keep theirs)"""
    physics_threads: int = 1
    """C threads stepping the arenas' physics"""

    # Self-play specific arguments
    sparse_scale: float = 0.01
    """weight of the +-1000 outcome reward, itself weighted 1 - c (none under --dense-floor 1.0)"""
    loss_scale: float = 1.0
    """multiplier of negative outcome rewards (losses; Sumo's timeout)"""
    timeout_sparse: float | None = None
    """outcome reward of both seats in a round that reaches the step limit with no winner, then terminal (None: the game's)"""
    dense_anneal_frac: float = 0.5
    """fraction of training over which the dense weight c falls linearly from 1 to 0"""
    dense_floor: float = 0.0
    """c never falls below this (a floor keeps the dense terms guiding once the sparse reward dominates)"""
    unhealthy_terminate: bool = False
    """end the learner's round as a loss at the first step its torso leaves [--low-z, --jump-z] (a training rule)"""
    snapshot_every: int = 5
    """add a snapshot of the learner to its opponent pool every this many iterations"""
    pool_size: int = 40
    """keep at most this many snapshots per role"""
    recent_frac: float = 0.5
    """sample opponents uniformly from the newest recent_frac of the pool (Bansal's delta)"""
    fixed_opponents: tuple[str, ...] = ("random", "zero")
    """fixed opponent specs mixed into the pool: random, zero, zoo:<id> or a checkpoint path"""
    fixed_opponent_prob: float = 0.25
    """probability that an opponent group plays a fixed opponent in an iteration"""
    opponent_groups: int = 4
    """arenas are split into this many groups, each with its own opponent per iteration"""
    frozen_role: int | None = None
    """asymmetric games: this role (0: agent0's, 1: agent1's) keeps its weights and every arena trains the other"""

    # to be filled in runtime
    batch_size: int = 0
    """the batch size (computed in runtime)"""
    minibatch_size: int = 0
    """the mini-batch size (computed in runtime)"""
    num_iterations: int = 0
    """the number of iterations (computed in runtime)"""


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


class Agent(nn.Module):
    def __init__(self, obs_dim, act_dim, hidden, mean_bound=None, init_logstd=0.0, heading=None):
        super().__init__()
        self.heading = heading  # --heading-inputs: obs_dim counts them; export_policy records the spec
        self.critic = mlp([obs_dim, *hidden, 1], out_std=1.0)
        self.actor_mean = mlp([obs_dim, *hidden, act_dim], out_std=0.01)
        self.actor_logstd = nn.Parameter(torch.full((1, act_dim), float(init_logstd)))
        self.mean_bound = mean_bound  # --tanh-mean: the mean is mean_bound * tanh(actor_mean(x))

    def get_value(self, x):
        return self.critic(x)

    def action_mean(self, x):
        mean = self.actor_mean(x)
        return mean if self.mean_bound is None else self.mean_bound * torch.tanh(mean)

    def get_action_and_value(self, x, action=None):
        action_mean = self.action_mean(x)
        probs = Normal(action_mean, self.actor_logstd.expand_as(action_mean).exp())
        if action is None:
            action = probs.sample()
        return action, probs.log_prob(action).sum(1), probs.entropy().sum(1), self.critic(x)


def outcome_reward(args, sparse, timeout=None):
    """The scaled outcome reward, losses weighted by --loss-scale; timeout: (N,) rounds that hit the step limit with no winner."""
    if args.timeout_sparse is not None and timeout is not None:
        sparse = np.where(timeout[:, None], args.timeout_sparse, sparse)
    return args.sparse_scale * np.where(sparse < 0, args.loss_scale * sparse, sparse)


def dense_weight(args, progress):
    """The dense reward's weight c at this fraction of training; the outcome's is 1 - c."""
    c = max(0.0, 1.0 - progress / args.dense_anneal_frac) if args.dense_anneal_frac > 0 else 0.0
    return max(c, args.dense_floor)


def step_limit(args, terminated, truncated, winner, unstable, t, limit):
    """With --timeout-sparse: the (N,) rounds that reach the step limit with no winner (not blow-ups),
    made terminal where the game truncates them. Returns (terminated, truncated, timeout or None)."""
    if args.timeout_sparse is None:
        return terminated, truncated, None
    timeout = (terminated | truncated) & (t >= limit) & (winner < 0) & ~unstable  # limit: Game.step_limit()
    return terminated | timeout, truncated & ~timeout, timeout


def unhealthy(args, torso_z, seat):
    """(N,) arenas whose learner (in seat[k] of arena k) has its torso outside [--low-z, --jump-z]."""
    k = np.arange(len(seat))
    return (torso_z[k, seat] < args.low_z) | (torso_z[k, seat] > args.jump_z)


def as_flags(names):
    return ", ".join("--" + k.replace("_", "-") for k in names)


def init_policy(
    path, env_id, seat, act_dim, hidden, tanh_mean=False, heading=None, move_vectors=False
) -> tuple[Policy, int | None, int | None, list]:
    """(policy, inputs carried over, samples, new inputs) from the checkpoint at `path`, for `seat`
    of env_id: of that seat, or of a symmetric game's seat agent0 for seat 1, mirrored
    (envs.symmetry.fold_mirror); of this game, or of another whose observation entries of the
    same name (`Game.obs_names`) carry over (envs.policy.transfer_inputs; the others, `new
    inputs`, start at zero weight; carried None: all, in the same places). `samples`: the env
    steps its run had trained for (what its observation statistics were computed from; None if
    the checkpoint does not say). CheckpointError when it is none of these, its sizes differ,
    the seat starts facing another way there, or it shares no entry. With `heading` (--heading-inputs),
    a policy without heading inputs gains them at zero weight (new inputs too), or with `move_vectors`
    takes them over from its world-frame vectors (then only the heading's cosine and sine are new);
    a policy of the same heading spec without a target rule takes on `heading`'s (--target-inputs)."""
    game = envs.game_class(env_id)
    policy, meta = load_policy(path, act_dim=act_dim)
    src = envs.game_class(meta["env_id"]) if meta["env_id"] in envs.ENV_IDS else None
    if src is None or policy.obs_dim != src.obs_dim:
        raise CheckpointError(
            f"{path!r} was made for {meta['env_id']!r} with obs_dim {policy.obs_dim}: not a game here, or not its size"
        )
    if list(policy.hidden) != list(hidden):
        raise CheckpointError(f"{path!r} has hidden layers {policy.hidden}, but --hidden is {list(hidden)}")
    if (policy.mean_bound is not None) != tanh_mean:
        squashed = "a squashed mean (--tanh-mean)" if policy.mean_bound is not None else "no squashed mean"
        raise CheckpointError(f"{path!r} has {squashed}, but --tanh-mean is {'on' if tanh_mean else 'off'}")
    if is_symmetric(meta["env_id"]) and meta["seat"] == "agent0" and seat == 1:
        policy = fold_mirror(policy, meta["env_id"])
    elif meta["seat"] != f"agent{seat}":
        raise CheckpointError(f"{path!r} plays seat {meta['seat']}; seat agent{seat} is needed here")
    if src.starts[seat][3] != game.starts[seat][3]:  # observations are in world axes: a policy knows one heading
        raise CheckpointError(f"{path!r}: seat agent{seat} of {meta['env_id']} starts facing another way than in {env_id}")
    samples = (meta.get("training") or {}).get("global_step")
    samples = int(samples) if isinstance(samples, (int, float)) and samples > 0 else None
    if heading and "target" in heading and policy.heading == {k: v for k, v in heading.items() if k != "target"}:
        policy.heading = heading  # --target-inputs: a walker of the same frame heads for the rule's point instead
    if policy.heading != heading and (policy.heading is not None or heading is None):
        raise CheckpointError(f"{path!r} has heading inputs {policy.heading}, but this run's are {heading} (--heading-inputs)")
    gained = list(range(game.obs_dim, game.obs_dim + heading_size(heading))) if policy.heading is None else []
    if gained and move_vectors:  # the vectors' inputs carry their statistics: only the cosine and sine are new
        gained = gained[:2]
    if src is game or (src.obs_names is not None and src.obs_names == game.obs_names):
        carried, new = None, []
    else:
        if policy.heading is not None:  # its heading inputs have no names to carry over by
            raise CheckpointError(f"{path!r} has heading inputs: it starts a policy of its own game only")
        if src.obs_names is None or game.obs_names is None:
            raise CheckpointError(
                f"{path!r} was made for {meta['env_id']}, whose observation entries are not named as {env_id}'s"
            )
        policy, carried = transfer_inputs(policy, src.obs_names, game.obs_names, src.obs_offsets, game.obs_offsets)
        if not carried:
            raise CheckpointError(f"{path!r} was made for {meta['env_id']}, which shares no observation entry with {env_id}")
        shared = set(src.obs_names)
        new = [j for j, n in enumerate(game.obs_names) if n not in shared]
    if gained:
        try:
            policy = add_heading_inputs(policy, heading, move_vectors, game.starts[seat][3])
        except ValueError as e:  # a start heading that it cannot convert (not along x)
            raise CheckpointError(f"{path!r}, seat agent{seat}: {e}") from e
    return policy, carried, samples, new + gained


def group_opponent(o, env_id, seat, seed, cache):
    """(opponent, kind) of an arena group whose opponent sits in `seat`; it acts on that seat's raw
    observations (`opponent_actions`), as envs.evaluate's agent of that seat does.

    o: a snapshot Policy of the learner (a symmetric game's is in agent0's frame: mirrored in seat
    agent1), or a fixed opponent spec, built as the evaluator builds a seat's agent (make_opponent:
    checked against the game and seat, a symmetric game's agent0 checkpoint mirrored in seat agent1;
    ValueError / CheckpointError) once per (spec, seat) in `cache`, then copied and reseeded with
    `seed` per call, so that two groups drawing `random` get two streams, as before the cache.
    """
    if not isinstance(o, str):
        return PolicyOpponent(o, mirror_env=env_id if is_symmetric(env_id) and seat == 1 else None), "snapshot"
    if (o, seat) not in cache:
        cache[o, seat] = make_opponent(o, env_id, seat=seat)
    opp = copy.copy(cache[o, seat])  # shares the (read-only) weights
    opp.seed(seed)
    return opp, type(opp).__name__


def opponent_actions(opponents, obs_all, seat, actions_seat):
    """Fill actions_seat[s][g] of each (g, opponent, kind) group, its opponent in seat s = 1 - seat[g]
    (groups never straddle the seats), from the raw observations of seat s (obs_all (N, 2, D))."""
    for g, opp, _ in opponents:
        s = 1 - seat[g[0]]
        actions_seat[s][g] = opp.act(obs_all[g, s].astype(np.float32))


if __name__ == "__main__":
    args = tyro.cli(Args)
    if args.resume:  # the saved run's settings, the command line on top; checked before anything is written
        try:
            state = load_state(args.resume, os.path.basename(__file__))
            args = resumed_args(Args, state["args"], RESUMABLE, lambda default: tyro.cli(Args, default=default))
        except RunError as e:
            raise SystemExit(f"error: {e}")
        if 0 < args.stop_iteration <= state["iteration"] and args.stop_iteration != state["args"]["stop_iteration"]:
            raise SystemExit(
                f"error: --stop-iteration {args.stop_iteration} is not after the resumed run's iteration "
                f"{state['iteration']}: the run would go on to its end"
            )
    if args.track:  # checked before anything is written
        try:
            import wandb
        except ImportError:
            raise SystemExit("error: --track needs Weights and Biases: pip install wandb (the project's `track` extra)")
    try:
        game_cls = envs.game_class(args.env_id)
    except ValueError as e:  # its message lists the valid ids
        raise SystemExit(f"error: --env-id: {e}")
    if args.num_envs < 2 or args.num_envs % 2 or args.num_steps < 1 or args.total_timesteps < 1:
        raise SystemExit("num_envs must be even and >= 2; num_steps and total_timesteps positive")
    # the game options that differ from the rules, refused where the game does not have them
    options = {k: getattr(args, k) for k in OPTIONS if getattr(args, k) != getattr(DEFAULTS, k)}
    foreign = [k for k in options if k not in game_cls.accepted_options()]
    if foreign:
        own = as_flags(game_cls.accepted_options())
        raise SystemExit(f"error: {as_flags(foreign)}: not options of {args.env_id} (its options: {own})")
    # sizes and counts checked before any compute: 0 failed after the first iteration (--save-every),
    # hours in (--recent-frac), or silently (--pool-size 0 kept every snapshot)
    for flag in ("num_minibatches", "update_epochs", "save_every", "snapshot_every", "pool_size", "opponent_groups"):
        if getattr(args, flag) < 1:
            raise SystemExit(f"error: --{flag.replace('_', '-')} must be >= 1, got {getattr(args, flag)}")
    if not 0 < args.recent_frac <= 1:
        raise SystemExit(f"error: --recent-frac must be in (0, 1], got {args.recent_frac}")
    if not 0 <= args.fixed_opponent_prob <= 1:
        raise SystemExit(f"error: --fixed-opponent-prob must be in [0, 1], got {args.fixed_opponent_prob}")
    if not args.fixed_opponents and args.fixed_opponent_prob > 0:
        raise SystemExit("error: --fixed-opponents is empty but --fixed-opponent-prob is above 0")
    symmetric = is_symmetric(args.env_id)
    num_roles = 1 if symmetric else 2
    if args.frozen_role is not None and (symmetric or args.frozen_role not in (0, 1)):
        what = "a symmetric game has one role" if symmetric else "roles are 0 and 1"
        raise SystemExit(f"error: --frozen-role {args.frozen_role}: {what}")
    # the roles that learn; a frozen one plays the learner from its pool (its one policy) and the fixed opponents
    learning = [r for r in range(num_roles) if r != args.frozen_role]
    if args.anchor_weight:  # each learner needs a start policy to be pulled toward
        kept = state.get("anchors", {}) if args.resume else {str(r): p for r, p in enumerate(args.init_policies) if p != "-"}
        missing = [r for r in learning if str(r) not in kept]
        if missing:
            raise SystemExit(
                f"error: --anchor-weight pulls each learner toward its start policy: role {missing[0]} has none"
                + (" kept in its state" if args.resume else " (--init-policies)")
            )
    # each role's batch (its arenas x num_steps) is split into equal minibatches: a remainder minibatch
    # of one sample has no advantage std, and its NaN spread into every weight
    role_batch = args.num_envs // len(learning) * args.num_steps
    if role_batch % args.num_minibatches or (args.norm_adv and role_batch // args.num_minibatches < 2):
        raise SystemExit(
            f"error: --num-minibatches {args.num_minibatches} must split the per-role batch of {role_batch} samples "
            f"(--num-envs {args.num_envs}{' / 2 roles' if len(learning) == 2 else ''} x --num-steps {args.num_steps}) "
            "into equal minibatches of 2 or more: "
            "pick --num-minibatches dividing it, or --num-steps / --num-envs to suit"
        )
    # every fixed opponent in each seat it will take (they play both), built now: a bad spec fails here, not hours in
    fixed_cache = {}
    for spec in args.fixed_opponents:
        for s in (0, 1):
            try:
                group_opponent(spec, args.env_id, s, 0, fixed_cache)
            except ValueError as e:  # CheckpointError included
                raise SystemExit(
                    f"error: --fixed-opponents {spec} (fixed opponents play both seats): {str(e).splitlines()[0]}"
                )
    if args.heading_inputs and game_cls.heading is None:
        raise SystemExit(f"error: --heading-inputs: {args.env_id} has none (games with them: KickAndDefend-v0)")
    if args.ego_frame and (args.heading_inputs or game_cls.ego_heading is None):
        raise SystemExit(
            "error: --ego-frame: --heading-inputs is its plain form, pick one"
            if args.heading_inputs
            else f"error: --ego-frame: {args.env_id} has no ego frame (games with one: KickAndDefend-v0)"
        )
    if args.target_inputs and not (args.ego_frame and game_cls.target is not None):
        raise SystemExit(
            f"error: --target-inputs: {args.env_id} has no target rule (games with one: KickAndDefend-v0)"
            if game_cls.target is None
            else "error: --target-inputs refines --ego-frame: set it too"
        )
    heading = check_heading(
        game_cls.ego_heading if args.ego_frame else game_cls.heading if args.heading_inputs else None, game_cls.obs_dim
    )
    # each role's networks' spec: the target rule is the kicker's (role and seat 0), the keeper reads the ball
    headings = [heading] * num_roles
    if args.bearing_frame is not None and not args.target_inputs:
        raise SystemExit("error: --bearing-frame points the kicker's frame at the target rule's point: set --target-inputs")
    if args.target_inputs:
        ego = heading["ego"] | (
            {"toward": game_cls.target_offset, "within": args.bearing_frame, "yaw": args.bearing_yaw}
            if args.bearing_frame is not None
            else {}
        )
        headings[0] = check_heading(heading | {"ego": ego, "target": game_cls.target}, game_cls.obs_dim)
    if args.heading_from_world and not (args.heading_inputs and any(p != "-" for p in args.init_policies)):
        raise SystemExit("error: --heading-from-world moves a start policy's vectors (--init-policies) to --heading-inputs")
    if args.start_logstd is not None and not args.resume and not any(p != "-" for p in args.init_policies):
        raise SystemExit("error: --start-logstd replaces the std of --init-policies; a fresh actor starts from --init-logstd")
    start_policies = {}  # role -> (the Policy it starts from, inputs carried over); loaded before the arenas are built
    if args.init_policies and not args.resume:  # a resumed run has its own weights (and the files may be gone)
        if len(args.init_policies) != num_roles:
            raise SystemExit(
                f"error: --init-policies needs {num_roles} entries (one per role, `-` for a fresh start), "
                f"got {len(args.init_policies)}"
            )
        for r, path in enumerate(args.init_policies):
            seat_r = 0 if symmetric else r
            try:
                if path != "-":
                    start_policies[r] = init_policy(
                        path,
                        args.env_id,
                        seat_r,
                        ACT_DIM[game_cls.morphologies[seat_r]],
                        args.hidden,
                        args.tanh_mean,
                        headings[r],
                        args.heading_from_world,
                    )
            except (CheckpointError, OSError) as e:
                raise SystemExit(f"error: --init-policies {path}: {str(e).splitlines()[0]}")
    args.batch_size = int(args.num_envs * args.num_steps)
    args.minibatch_size = int(args.batch_size // args.num_minibatches)
    args.num_iterations = max(1, args.total_timesteps // args.batch_size)
    if dense_weight(args, 1.0) >= 1.0:  # c never leaves 1: easy to miss in a phase that resumes such a run
        print("note: the dense weight c stays at 1 (--dense-floor): the outcome reward has weight 0 in this run")
    if args.resume and args.run_dir and os.path.abspath(args.run_dir) != os.path.dirname(os.path.abspath(args.resume)):
        # a new phase from another run's state: it goes on from a copy in its own folder, the source untouched
        dest = os.path.join(args.run_dir, "state.pt")
        if os.path.exists(dest) and not filecmp.cmp(dest, args.resume, shallow=False):
            raise SystemExit(f"error: --run-dir {args.run_dir} holds another state.pt: continue it with --resume {dest}")
        os.makedirs(args.run_dir, exist_ok=True)
        shutil.copyfile(args.resume, dest + ".tmp")
        os.replace(dest + ".tmp", dest)
        args.resume = dest
    run_name = f"{args.env_id}__{args.exp_name}__{args.seed}__{int(time.time())}"
    if args.resume:
        run_dir = os.path.dirname(os.path.abspath(args.resume))
    else:
        try:
            run_dir = new_run_dir(args.run_dir, f"runs/{run_name}", args.overwrite)
        except RunError as e:
            raise SystemExit(f"error: {e}")
    args.run_dir, run_name = run_dir, os.path.basename(run_dir)
    if args.track:
        wandb.init(
            project=args.wandb_project_name,
            entity=args.wandb_entity,
            sync_tensorboard=True,
            config=vars(args),
            name=run_name,
            save_code=True,
        )
    # a resumed run's curve goes on from its saved step: what was logged after it is dropped (purge_step)
    writer = SummaryWriter(run_dir, purge_step=int(state["global_step"]) + 1 if args.resume else None)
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
    rng = np.random.default_rng(args.seed)

    # arena setup: arena k has learner role `role[k]` in seat `seat[k]`
    game = game_cls(**options)
    arenas = Arenas(game, args.num_envs, nthread=args.physics_threads)
    arenas.seed([args.seed + i for i in range(args.num_envs)])
    half = args.num_envs // 2
    seat = np.array([0] * half + [1] * half)
    if args.frozen_role is not None:  # every arena is the learning role's, in its own seat
        seat[:] = 1 - args.frozen_role
    role = np.zeros(args.num_envs, dtype=int) if symmetric else seat.copy()
    opp_role = role if symmetric else 1 - role
    # opponent groups never straddle the two halves (seats, or roles in asymmetric games)
    groups = [
        g
        for h in (np.arange(half), np.arange(half, args.num_envs))
        for g in np.array_split(h, max(1, args.opponent_groups // 2))
        if len(g)
    ]
    perm, sign = mirror_map(args.env_id) if symmetric else (None, None)

    def learner_obs(obs_all, r):
        """Observations of role r's learner in each of its arenas (seat-1 ones mirrored), with their heading inputs."""
        ids = role_ids[r]
        o = obs_all[ids, seat[ids]]
        if symmetric:
            m = seat[ids] == 1
            o[m] = o[m][:, perm] * sign
        return with_heading_inputs(o, headings[r])

    obs_dim, act_dims = game.obs_dim + heading_size(heading), arenas.act_dims  # the networks' inputs
    role_ids = [np.flatnonzero(role == r) for r in range(num_roles)]
    # --tanh-mean: each role's mean squashed into its seat's action bound
    mean_bounds = [arenas.action_bounds[0 if symmetric else r] if args.tanh_mean else None for r in range(num_roles)]
    agents = [
        Agent(obs_dim, act_dims[r if not symmetric else 0], args.hidden, mean_bounds[r], args.init_logstd, headings[r])
        for r in range(num_roles)
    ]
    optimizers = [optim.Adam(a.parameters(), lr=args.learning_rate, eps=1e-5) for a in agents]
    obs_rms = [RunningMeanStd((obs_dim,)) for _ in range(num_roles)]
    # the scripts' reward scaling, unclipped as the shipped victims were trained
    reward_scalers = [RewardScaler(len(ids), args.gamma, clip=np.inf) for ids in role_ids]
    pools = [[] for _ in range(num_roles)]  # snapshots: Policy state dicts
    global_step, start_iteration = 0, 1

    new_inputs = {}  # role -> the inputs its start policy lacks: they take the first rollout's statistics
    anchors = {}  # role -> its start policy, which --anchor-weight pulls it toward
    for r, (policy, carried, samples, new) in start_policies.items():
        sd = {k: v for k, v in policy.state_dict().items() if k.startswith("actor")}
        agents[r].load_state_dict(sd, strict=False)  # the critic starts fresh
        if args.start_logstd is not None:  # a converged policy's small std lets PPO's KL bound move its mean little
            agents[r].actor_logstd.data.fill_(args.start_logstd)
        obs_rms[r].mean, obs_rms[r].var = policy.obs_mean.double().numpy(), policy.obs_var.double().numpy()
        # The statistics are part of the policy: they keep the weight of the samples they came from, as
        # if that run went on. With a rollout's weight they drifted within ~10 iterations on the new
        # game's (shorter, falling) rounds, and a walking runner fell at every round with lr 0.
        obs_rms[r].count = float(samples or role_batch)
        if new:
            new_inputs[r] = new
        # the start policy as it starts (its heading inputs' statistics are the first rollout's, at zero weight)
        anchors[r] = {
            "actor_mean": copy.deepcopy(agents[r].actor_mean.state_dict()),
            "obs_mean": policy.obs_mean.clone(),
            "obs_var": policy.obs_var.clone(),
            "actor_logstd": policy.actor_logstd.detach().clone(),
        }
        inputs = (
            (
                f" (and {len(new)} heading inputs at zero weight{'; the vectors moved to theirs' if args.heading_from_world else ''})"
                if new
                else ""
            )
            if carried is None
            else f" ({carried} of the game's {game_cls.obs_dim} inputs, by name; the others at zero weight)"
        )
        weight = f"{samples} samples" if samples else f"one rollout ({role_batch} samples; the checkpoint has no step count)"
        std = "" if args.start_logstd is None else f"; log std set to {args.start_logstd}"
        print(
            f"role {r}: actor and observation statistics from {args.init_policies[r]}{inputs}; statistics weigh {weight}{std}"
        )

    if args.resume:  # load_state and resumed_args checked it: same game, sizes and network
        for r in range(num_roles):
            agents[r].load_state_dict(state["agents"][r])
            optimizers[r].load_state_dict(state["optimizers"][r])
            obs_rms[r].load_state_dict(state["obs_rms"][r])
            reward_scalers[r].rms.load_state_dict(state["ret_rms"][r])
            pools[r] = state["pools"][r]
        anchors = {int(r): a for r, a in state.get("anchors", {}).items()}
        global_step, start_iteration = int(state["global_step"]), int(state["iteration"]) + 1
        rng = np.random.default_rng(args.seed + start_iteration)
        torch.manual_seed(args.seed + start_iteration)
        arenas.seed([args.seed + start_iteration * args.num_envs + i for i in range(args.num_envs)])
        print(f"resumed {args.resume} at step {global_step}, iteration {start_iteration}")

    def snapshot(r):
        policy = export_policy(agents[r], obs_rms[r], args.hidden)
        sd = {k: v.clone() for k, v in policy.state_dict().items()}
        pools[r].append(sd)
        del pools[r][: -args.pool_size]

    def sample_opponent(r):
        """A policy from the newest recent_frac of role r's pool, or a fixed opponent."""
        if not pools[r] or rng.random() < args.fixed_opponent_prob:
            return args.fixed_opponents[rng.integers(len(args.fixed_opponents))]
        recent = pools[r][int(len(pools[r]) * (1 - args.recent_frac)) :]
        policy = Policy(
            game.obs_dim, act_dims[0 if symmetric else r], args.hidden, mean_bound=mean_bounds[r], heading=headings[r]
        )
        policy.load_state_dict(recent[rng.integers(len(recent))])
        return policy

    def save_state(iteration):
        state = {
            "script": os.path.basename(__file__),
            "args": vars(args),
            "env_id": args.env_id,
            "global_step": global_step,
            "iteration": iteration,
            "agents": [a.state_dict() for a in agents],
            "optimizers": [o.state_dict() for o in optimizers],
            "obs_rms": [m.state_dict() for m in obs_rms],
            "ret_rms": [s.rms.state_dict() for s in reward_scalers],  # the returns start anew on resume
            "pools": pools,
            "anchors": {str(r): a for r, a in anchors.items()},
        }
        try:
            atomic_save(state, os.path.join(run_dir, "state.pt"))
            for r in range(num_roles):
                name = "policy.pt" if num_roles == 1 else f"policy_agent{r}.pt"
                save_policy(
                    os.path.join(run_dir, name),
                    export_policy(agents[r], obs_rms[r], args.hidden),
                    env_id=args.env_id,
                    seat=f"agent{r}",
                    action_bound=arenas.action_bounds[r],
                    training={
                        "script": "train_zoo.py",
                        "seed": args.seed,
                        "global_step": global_step,
                        "iteration": iteration,
                        "args": {k: str(v) for k, v in vars(args).items()},
                    },
                )
        except ValueError as e:  # non-finite weights: the run diverged; the last good state stays
            raise SystemExit(f"error: {e}")

    # ALGO Logic: Storage setup, per role (T, arenas of the role, ...)
    n_r = [len(ids) for ids in role_ids]
    store = [
        dict(
            obs=torch.zeros((args.num_steps, n, obs_dim)),
            actions=torch.zeros((args.num_steps, n, act_dims[0 if symmetric else r])),
            logprobs=torch.zeros((args.num_steps, n)),
            rewards=torch.zeros((args.num_steps, n)),
            dones=torch.zeros((args.num_steps, n)),
            values=torch.zeros((args.num_steps, n)),
        )
        for r, n in enumerate(n_r)
    ]
    raw_obs = [np.zeros((args.num_steps, n, obs_dim)) for n in n_r]

    # TRY NOT TO MODIFY: start the game
    stop = StopSignal()  # SIGINT / SIGTERM: finish this iteration, save, exit non-zero
    start_time = time.time()
    step_at_start = global_step
    obs_all = arenas.reset()
    next_done = [torch.zeros(n) for n in n_r]
    no_falls = np.zeros(args.num_envs, dtype=bool)  # without --unhealthy-terminate
    for iteration in range(start_iteration, args.num_iterations + 1):
        # Annealing the rate if instructed to do so.
        frac = 1.0 - (iteration - 1.0) / args.num_iterations
        if args.anneal_lr:
            for o in optimizers:
                o.param_groups[0]["lr"] = frac * args.learning_rate
        c = dense_weight(args, (iteration - 1.0) / args.num_iterations)
        if (iteration - 1) % args.snapshot_every == 0:
            for r in range(num_roles):
                if r in learning or not pools[r]:  # a frozen role's pool holds its one policy (or a resumed run's past)
                    snapshot(r)
        # one opponent per group for this rollout; opponents play seat 1 - seat[k]
        opponents = []
        for g in groups:
            r_opp = opp_role[g[0]]
            o = sample_opponent(r_opp)
            seed = int(rng.integers(2**31)) if isinstance(o, str) else None  # the draws of the stream as before the cache
            opponents.append((g, *group_opponent(o, args.env_id, 1 - seat[g[0]], seed, fixed_cache)))
        outcomes = {"win": 0, "tie": 0, "loss": 0, "fell": 0}
        outcome_by_kind = {}
        ep_lengths = []

        for step in range(args.num_steps):
            global_step += args.num_envs
            actions_seat = [np.zeros((args.num_envs, act_dims[0])), np.zeros((args.num_envs, act_dims[1]))]
            for r in learning:
                ids = role_ids[r]
                o = learner_obs(obs_all, r)
                raw_obs[r][step] = o
                x = torch.tensor(obs_rms[r].normalize(o, 10.0), dtype=torch.float32)
                store[r]["obs"][step] = x
                store[r]["dones"][step] = next_done[r]
                # ALGO LOGIC: action logic
                with torch.no_grad():
                    action, logprob, _, value = agents[r].get_action_and_value(x)
                store[r]["values"][step] = value.flatten()
                store[r]["actions"][step] = action
                store[r]["logprobs"][step] = logprob
                a = action.numpy()
                for s in (0, 1):
                    m = seat[ids] == s
                    actions_seat[s][ids[m]] = a[m]
            opponent_actions(opponents, obs_all, seat, actions_seat)

            # TRY NOT TO MODIFY: execute the game and log data.
            obs_all, reward, terminated, truncated, info = arenas.step(*actions_seat)
            dense = info["reward_move"]  # as the game options weight it
            terminated, truncated, timeout = step_limit(
                args, terminated, truncated, info["winner"], info["unstable"], arenas.t, game.step_limit()
            )
            sparse, fell = info["reward_sparse"], no_falls
            if args.unhealthy_terminate:  # the learner's round ends here, as a loss for it
                fell = unhealthy(args, arenas.torso_z, seat) & ~(terminated | truncated)
                sparse = sparse.copy()
                sparse[fell, seat[fell]] = -SPARSE
                terminated = terminated | fell
            shaped = c * dense + (1 - c) * outcome_reward(args, sparse, timeout)
            done = terminated | truncated
            for r in learning:
                ids = role_ids[r]
                rew = shaped[ids, seat[ids]]
                rew = torch.tensor(reward_scalers[r](rew, done[ids]), dtype=torch.float32)
                trunc = truncated[ids]
                if trunc.any():  # a time limit is not a terminal state: bootstrap from the final obs
                    x = torch.tensor(obs_rms[r].normalize(learner_obs(obs_all, r)[trunc], 10.0), dtype=torch.float32)
                    with torch.no_grad():
                        rew[torch.from_numpy(trunc)] += args.gamma * agents[r].get_value(x).flatten()
                store[r]["rewards"][step] = rew
                next_done[r] = torch.tensor(done[ids], dtype=torch.float32)
            if done.any():
                ids = np.flatnonzero(done)
                for k in ids:
                    w = info["winner"][k]
                    res = "fell" if fell[k] else "tie" if w < 0 else ("win" if w == seat[k] else "loss")
                    outcomes[res] += 1
                    ep_lengths.append(int(arenas.t[k]))
                    kind = next(name for g, _, name in opponents if k in g)
                    if num_roles == 2:  # asymmetric games: whose opponent it was
                        kind = f"agent{seat[k]}_{kind}"
                    outcome_by_kind.setdefault(kind, []).append(res == "win")
                obs_all = arenas.reset(ids)

        # bootstrap value if not done; update obs normaliser with this rollout
        for r in learning:
            S, agent = store[r], agents[r]
            with torch.no_grad():
                x = torch.tensor(obs_rms[r].normalize(learner_obs(obs_all, r), 10.0), dtype=torch.float32)
                next_value = agent.get_value(x).reshape(1, -1)
                advantages, returns = compute_gae(
                    S["rewards"], S["values"], S["dones"], next_value, next_done[r], args.gamma, args.gae_lambda
                )
            if iteration == start_iteration and r in new_inputs:  # this game's own statistics for them
                new_x = raw_obs[r].reshape(-1, obs_dim)[:, new_inputs[r]]
                obs_rms[r].mean[new_inputs[r]], obs_rms[r].var[new_inputs[r]] = new_x.mean(0), new_x.var(0)
            obs_rms[r].update(raw_obs[r].reshape(-1, obs_dim))

            # flatten the batch
            b_obs = S["obs"].reshape((-1, obs_dim))
            if args.anchor_weight:  # the start policy's mean actions, on its own statistics
                an = anchors[r]
                with torch.no_grad():
                    x0 = torch.tensor(raw_obs[r].reshape(-1, obs_dim), dtype=torch.float32)
                    x0 = torch.clamp((x0 - an["obs_mean"]) / torch.sqrt(an["obs_var"] + 1e-8), -10.0, 10.0)
                    anchor_net = copy.deepcopy(agent.actor_mean)
                    anchor_net.load_state_dict(an["actor_mean"])
                    b_anchor = anchor_net(x0)
                    b_anchor = b_anchor if agent.mean_bound is None else agent.mean_bound * torch.tanh(b_anchor)
                    anchor_std = an["actor_logstd"].exp()
            b_logprobs = S["logprobs"].reshape(-1)
            b_actions = S["actions"].reshape((-1, S["actions"].shape[-1]))
            b_advantages = advantages.reshape(-1)
            b_returns = returns.reshape(-1)
            b_values = S["values"].reshape(-1)

            # Optimizing the policy and value network
            batch_size = b_obs.shape[0]
            minibatch_size = batch_size // args.num_minibatches
            b_inds = np.arange(batch_size)
            clipfracs = []
            for epoch in range(args.update_epochs):
                np.random.shuffle(b_inds)
                for start in range(0, batch_size, minibatch_size):
                    mb_inds = b_inds[start : start + minibatch_size]
                    _, newlogprob, entropy, newvalue = agent.get_action_and_value(b_obs[mb_inds], b_actions[mb_inds])
                    logratio = newlogprob - b_logprobs[mb_inds]
                    ratio = logratio.exp()
                    with torch.no_grad():
                        old_approx_kl = (-logratio).mean()
                        approx_kl = ((ratio - 1) - logratio).mean()
                        clipfracs += [((ratio - 1.0).abs() > args.clip_coef).float().mean().item()]
                    mb_advantages = b_advantages[mb_inds]
                    if args.norm_adv:
                        mb_advantages = (mb_advantages - mb_advantages.mean()) / (mb_advantages.std() + 1e-8)
                    pg_loss1 = -mb_advantages * ratio
                    pg_loss2 = -mb_advantages * torch.clamp(ratio, 1 - args.clip_coef, 1 + args.clip_coef)
                    pg_loss = torch.max(pg_loss1, pg_loss2).mean()
                    v_loss = value_loss(
                        newvalue.view(-1), b_values[mb_inds], b_returns[mb_inds], args.clip_coef, args.clip_vloss
                    )
                    entropy_loss = entropy.mean()
                    loss = pg_loss - args.ent_coef * entropy_loss + v_loss * args.vf_coef
                    if args.anchor_weight:
                        diff = (agent.action_mean(b_obs[mb_inds]) - b_anchor[mb_inds]) / anchor_std
                        anchor_loss = 0.5 * (diff**2).sum(1).mean()
                        loss = loss + args.anchor_weight * anchor_loss
                    optimizers[r].zero_grad()
                    loss.backward()
                    nn.utils.clip_grad_norm_(agent.parameters(), args.max_grad_norm)
                    optimizers[r].step()
                if args.target_kl is not None and approx_kl > args.target_kl:
                    break

            y_pred, y_true = b_values.numpy(), b_returns.numpy()
            var_y = np.var(y_true)
            explained_var = np.nan if var_y == 0 else 1 - np.var(y_true - y_pred) / var_y
            p = f"role{r}/" if num_roles > 1 else ""
            writer.add_scalar(f"losses/{p}value_loss", v_loss.item(), global_step)
            writer.add_scalar(f"losses/{p}policy_loss", pg_loss.item(), global_step)
            writer.add_scalar(f"losses/{p}entropy", entropy_loss.item(), global_step)
            if args.anchor_weight:
                writer.add_scalar(f"losses/{p}anchor_loss", anchor_loss.item(), global_step)
            writer.add_scalar(f"losses/{p}old_approx_kl", old_approx_kl.item(), global_step)
            writer.add_scalar(f"losses/{p}approx_kl", approx_kl.item(), global_step)
            writer.add_scalar(f"losses/{p}clipfrac", np.mean(clipfracs), global_step)
            writer.add_scalar(f"losses/{p}explained_variance", explained_var, global_step)

        # TRY NOT TO MODIFY: record rewards for plotting purposes
        n_ep = sum(outcomes.values())
        wins_by_role = {}  # asymmetric games: each role's learner on its own (the totals mix them)
        for kind, wins in outcome_by_kind.items() if num_roles == 2 else ():
            wins_by_role.setdefault(kind.split("_", 1)[0], []).extend(wins)  # the kinds are agent<seat>_<kind>
        sps = int((global_step - step_at_start) / (time.time() - start_time))
        writer.add_scalar("charts/learning_rate", optimizers[0].param_groups[0]["lr"], global_step)
        writer.add_scalar("charts/dense_coef", c, global_step)
        writer.add_scalar("charts/SPS", sps, global_step)
        if n_ep:
            writer.add_scalar("charts/win_rate", outcomes["win"] / n_ep, global_step)
            writer.add_scalar("charts/non_loss_rate", (outcomes["win"] + outcomes["tie"]) / n_ep, global_step)
            writer.add_scalar("charts/episodic_length", np.mean(ep_lengths), global_step)
            for kind, wins in outcome_by_kind.items():
                writer.add_scalar(f"charts/win_rate_vs_{kind}", np.mean(wins), global_step)
            for role, wins in wins_by_role.items():
                writer.add_scalar(f"charts/{role}_win_rate", np.mean(wins), global_step)
        kinds = " ".join(f"{k}:{np.mean(v):.2f}({len(v)})" for k, v in sorted(outcome_by_kind.items()))
        kinds += "".join(f" | {k} win {np.mean(v):.2f}({len(v)})" for k, v in sorted(wins_by_role.items()))
        print(
            f"iter {iteration}/{args.num_iterations} step {global_step} SPS {sps} c {c:.2f} "
            f"episodes {n_ep} (mean length {np.mean(ep_lengths) if n_ep else 0:.0f}) win {outcomes['win']} tie {outcomes['tie']} loss {outcomes['loss']} fell {outcomes['fell']} | {kinds}",
            flush=True,
        )
        if stop.signum or iteration % args.save_every == 0 or iteration in (args.num_iterations, args.stop_iteration):
            save_state(iteration)
        if stop.signum or iteration == args.stop_iteration:
            break

    writer.close()
    if stop.signum:
        print(
            f"interrupted at step {global_step}: state saved to {os.path.join(run_dir, 'state.pt')} "
            f"(continue with --resume {os.path.join(run_dir, 'state.pt')})",
            flush=True,
        )
        raise SystemExit(stop.exit_code)
