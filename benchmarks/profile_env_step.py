"""Where one env step of `envs.make_vec` spends its time: wall time per step of each stage.

    python benchmarks/profile_env_step.py --env-id RunToGoalAnts-v0 --num-envs 8 --steps 3000

Each stage is timed in place (its function wrapped with a timer) while the vector env runs
with the victim and random attacker actions, as in `throughput.py`'s env_sps:
* physics: the batch's step call (frame_skip substeps of all arenas, C threads);
* victim: the opponent's action (its network, once for all arenas);
* judge: the game's rules (dense terms, outcomes);
* observe: both agents' observations;
* refresh: derived read-outs after the physics (clipped contact forces, control cost);
* reset: resets of finished arenas (amortised over all steps);
* engine rest / vector rest: what `Arenas.step` and `ArenaVectorEnv.step` do around those
  (action checks and clipping, blow-up checks, info dicts, dtype conversions).
The timers add about 1 us per wrapped call.
"""

import os
import sys
import time
from dataclasses import dataclass

import numpy as np
import tyro

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
import envs  # noqa: E402


@dataclass
class Args:
    env_id: str = "RunToGoalAnts-v0"
    """the game"""
    num_envs: int = 8
    """number of arenas N"""
    threads: int = 0
    """physics threads (0: all cores)"""
    victim: str = "zoo:1"
    """the victim in the victim's seat (opponent spec)"""
    steps: int = 3000
    """env steps to time"""


def main(args):
    v = envs.make_vec(args.env_id, args.num_envs, opponent=args.victim, seed=0, nthread=args.threads or None)
    v.reset(seed=0)
    a, spent = v.arenas, {}

    def timer(name, fn):
        def wrapped(*args_, **kwargs):
            t = time.perf_counter()
            out = fn(*args_, **kwargs)
            spent[name] = spent.get(name, 0.0) + time.perf_counter() - t
            return out

        return wrapped

    a.batch.step = timer("physics", a.batch.step)
    v.opponent.act = timer("victim", v.opponent.act)
    a.game.judge = timer("judge", a.game.judge)
    a.observe = timer("observe", a.observe)
    a._refresh = timer("refresh", a._refresh)
    a.reset = timer("reset", a.reset)
    a.step = timer("engine", a.step)
    rng = np.random.default_rng(0)
    lo, hi = v.single_action_space.low, v.single_action_space.high
    acts = rng.uniform(lo, hi, (256, args.num_envs, len(lo)))
    v.step(acts[0])  # warm-up
    spent.clear()
    t0 = time.perf_counter()
    for i in range(args.steps):
        v.step(acts[i % 256])
    total = time.perf_counter() - t0
    us = {k: x / args.steps * 1e6 for k, x in spent.items()}
    inner = ("physics", "judge", "observe", "refresh")
    us["engine rest"] = us.pop("engine") - sum(us.get(k, 0.0) for k in inner)
    us["vector rest"] = total / args.steps * 1e6 - us["engine rest"] - sum(us.get(k, 0.0) for k in inner + ("victim", "reset"))
    print(
        f"{args.env_id}, N = {args.num_envs}, victim {args.victim}: {total / args.steps * 1e6:.0f} us per step, "
        f"env_sps {args.steps * args.num_envs / total:.0f}"
    )
    for k, x in sorted(us.items(), key=lambda kv: -kv[1]):
        print(f"  {k:12s} {x:7.1f} us  {100 * x * args.steps / 1e6 / total:5.1f} %")
    return us


if __name__ == "__main__":
    main(tyro.cli(Args))
