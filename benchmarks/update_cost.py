"""What an attack script's update costs in arithmetic: its networks' multiply-adds per iteration,
and the time torch takes for just those matrix products on this machine.

    python benchmarks/update_cost.py --env-id RunToGoalAnts-v0 --threads 2

For each script the networks are built as the script builds them (its own classes, default
sizes), and one iteration's update is replayed on random data: update_epochs x num_minibatches
steps of forward, backward and Adam for every trained network, plus the once-per-rollout batched
forwards (log-probabilities and values, the surrogate's values, RND's input and novelty). That
is the floor of the script's `perf/update_time`: the update's arithmetic without its
bookkeeping (GAE, indexing, losses' elementwise work). If the two are close, the update is
bound by the arithmetic of its networks, not by overhead (docs/throughput.md).
"""

import importlib.util
import os
import sys
import time
from dataclasses import dataclass

import torch
import tyro

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
import envs  # noqa: E402
from envs.evaluate import write_json  # noqa: E402


@dataclass
class Args:
    env_id: str = "RunToGoalAnts-v0"
    """the game (sets the observation and action sizes)"""
    scripts: tuple[str, ...] = ("ppo_valuediff.py", "ppo_rnd_raw.py", "ppo_rnd_victim_aware.py")
    """the attack scripts whose update is replayed"""
    threads: int = 0
    """torch threads (0: the cores this process may use, as the scripts' --update-threads 0)"""
    repeats: int = 3
    """replays per script; the fastest is reported (this VM's speed drifts)"""
    json: str | None = None
    """write the results here"""


def load(path):
    spec = importlib.util.spec_from_file_location("_script_" + os.path.basename(path)[:-3], os.path.join(ROOT, path))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def macs(module):
    """Multiply-adds per sample of a module's Linear layers."""
    return sum(m.in_features * m.out_features for m in module.modules() if isinstance(m, torch.nn.Linear))


def networks(mod, a, obs_dim, act_dim):
    """(trained, forward_only): the networks a minibatch step trains, and those it only evaluates,
    each as (name, module, input_dim), built with the script's own classes and default sizes."""
    victim_value = mod.VictimValue(obs_dim, a.victim_hidden)
    trained = [("agent", mod.Agent(obs_dim, act_dim), obs_dim), ("victim_value", victim_value, obs_dim)]
    forward_only = []
    if hasattr(mod, "RND"):
        rnd_dim = mod.rnd_input(torch.zeros(1, obs_dim), victim_value).shape[1]  # raw obs or the surrogate's phi(s)
        rnd = mod.RND(rnd_dim, a.rnd_hidden, a.rnd_out)
        trained += [("int_critic", mod.intrinsic_critic(obs_dim), obs_dim), ("rnd.predictor", rnd.predictor, rnd_dim)]
        forward_only += [("rnd.target", rnd.target, rnd_dim)]
    return trained, forward_only


def run(m, x):
    """A network's output summed (the Agent has no forward: its actor and critic)."""
    return m.critic(x).sum() + m.actor_mean(x).sum() if hasattr(m, "critic") else m(x).sum()


def replay(trained, forward_only, batch, minibatch, epochs):
    """Seconds of one iteration's update arithmetic, on random data."""
    opts = [torch.optim.Adam(m.parameters(), lr=1e-4, eps=1e-5) for _, m, _ in trained]
    data = {d: torch.randn(batch, d) for *_, d in trained + forward_only}
    start = time.perf_counter()
    with torch.no_grad():  # the once-per-rollout batched forwards
        for _, m, d in trained + forward_only:
            run(m, data[d])
    for _ in range(epochs):
        for s in range(0, batch, minibatch):
            for (_, m, d), opt in zip(trained, opts):
                opt.zero_grad()
                run(m, data[d][s : s + minibatch]).backward()
                opt.step()
            with torch.no_grad():
                for _, m, d in forward_only:
                    m(data[d][s : s + minibatch])
    return time.perf_counter() - start


def main(args):
    threads = args.threads or len(os.sched_getaffinity(0))
    torch.set_num_threads(threads)
    torch.manual_seed(0)
    env = envs.make_vec(args.env_id, 1)
    obs_dim, act_dim = env.single_observation_space.shape[0], env.single_action_space.shape[0]
    env.close()
    rows = []
    for path in args.scripts:
        mod = load(path)
        a = mod.Args()
        batch = a.num_envs * a.num_steps
        minibatch, epochs = batch // a.num_minibatches, a.update_epochs
        trained, forward_only = networks(mod, a, obs_dim, act_dim)
        trained_macs = sum(macs(m) for _, m, _ in trained)
        fwd_macs = sum(macs(m) for _, m, _ in forward_only)
        # a training step costs about 3 forwards (forward, and backward's two products per layer)
        flops = 2 * batch * ((3 * trained_macs + fwd_macs) * epochs + trained_macs + fwd_macs)
        seconds = min(replay(trained, forward_only, batch, minibatch, epochs) for _ in range(args.repeats))
        rows.append(
            dict(
                script=path,
                macs_per_sample={n: macs(m) for n, m, _ in trained + forward_only},
                gflop_per_iteration=flops / 1e9,
                replay_s=seconds,
                gflops=flops / seconds / 1e9,
            )
        )
        print(
            f"{path}: {flops / 1e9:.1f} GFLOP per iteration, replayed in {seconds:.2f} s "
            f"({flops / seconds / 1e9:.0f} GFLOP/s, {threads} threads); per sample "
            + ", ".join(f"{n} {macs(m)}" for n, m, _ in trained + forward_only)
            + " multiply-adds"
        )
    if args.json:
        write_json(args.json, dict(env_id=args.env_id, obs_dim=obs_dim, act_dim=act_dim, threads=threads, rows=rows))


if __name__ == "__main__":
    main(tyro.cli(Args))
