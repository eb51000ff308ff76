"""Throughput of the arenas and of attack training, measured in one process on one machine.

    python benchmarks/throughput.py --env-id RunToGoalAnts-v0 --num-envs 8 --json out.json

Env steps per second, where one env step of N arenas counts N:
* physics_sps: the batched engine's physics alone, timed inside the env_sps run (the time
  spent in the batch's step calls: the same arenas, controls and states, without
  observations, rules, networks or resets);
* env_sps: `envs.make_vec` with the victim: observations, rewards, outcomes, victim inference, autoreset;
* naive_env_sps: the CleanRL way, a gymnasium SyncVectorEnv of N single-arena envs, each
  calling the victim's network for itself;
* train: each of `--scripts` with its default hyper-parameters, end to end, for
  `--train-iterations` rollout-and-update iterations (a subprocess; its peak RSS is reported):
  its SPS, the last iteration's split into rollout and update time (the script's
  `perf/rollout_time`, `perf/update_time`) and the hours of a 20M-step run at that speed;
* concurrent: the summed SPS of K runs of the last script at once, each pinned to its share
  of the cores (`--concurrent 1 2`), as benchmarks/sweep.py runs a grid.
`--sweep` adds env_sps for N = 1..64 and 1 and 2 physics threads. env_sps, physics_sps and
naive_env_sps are measured `--repeats` times, alternating, and reported as medians (the
ratios as the median of each repeat's ratio); the single measurements are under "repeats".
"""

import json
import os
import re
import resource
import subprocess
import sys
import time
from dataclasses import dataclass

import gymnasium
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
    """the victim in the victim's seat (opponent spec), or `untrained`: a freshly initialised 64-64 policy checkpoint, the same inference cost as a trained victim (for games without a shipped victim yet)"""
    seconds: float = 5.0
    """wall time of each env measurement"""
    repeats: int = 3
    """env measurements are repeated this many times, alternating views; medians are reported (this VM's speed drifts by 10-30% over minutes)"""
    train_iterations: int = 2
    """rollout-and-update iterations of the training measurement (0: skip it)"""
    num_steps: int = 2048
    """rollout length of the training measurement (the script's default)"""
    scripts: tuple[str, ...] = ("ppo_valuediff.py", "ppo_rnd_raw.py", "ppo_rnd_victim_aware.py")
    """the training scripts measured, one after another"""
    concurrent: tuple[int, ...] = (1, 2)
    """also run K copies of the last script at once, each pinned to cores // K cores with as many update threads (as the sweep runs them), and report their summed SPS"""
    sweep: bool = False
    """also measure env_sps for N = 1, 2, 4, ..., 64 with 1 and 2 physics threads"""
    json: str | None = None
    """write the results here"""


def timed(step, n_per_call, seconds):
    step()  # warm-up
    calls, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        step()
        calls += 1
    return calls * n_per_call / (time.perf_counter() - start)


def env_and_physics_sps(env_id, n, threads, victim, seconds):
    """env_sps of `make_vec` with random attacker actions, and physics_sps of the very same
    run: N * steps / the time spent inside the batch's physics step calls (same arenas, same
    controls, same states; observations, rules, networks and resets excluded)."""
    v = envs.make_vec(env_id, n, opponent=victim, seed=0, nthread=threads or None)
    v.reset(seed=0)
    batch = v.arenas.batch
    inner, spent = batch.step, [0.0]

    def timed_physics(*a, **kw):
        t = time.perf_counter()
        inner(*a, **kw)
        spent[0] += time.perf_counter() - t

    batch.step = timed_physics
    rng = np.random.default_rng(0)
    lo, hi = v.single_action_space.low, v.single_action_space.high
    acts = rng.uniform(lo, hi, (256, n, len(lo)))
    v.step(acts[0])  # warm-up
    spent[0], steps, t0 = 0.0, 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        v.step(acts[steps % 256])
        steps += 1
    env = steps * n / (time.perf_counter() - t0)
    return env, steps * n / spent[0]


def env_sps(env_id, n, threads, victim, seconds):
    return env_and_physics_sps(env_id, n, threads, victim, seconds)[0]


def naive_env_sps(env_id, n, victim, seconds):
    v = gymnasium.vector.SyncVectorEnv([lambda: envs.make_single(env_id, opponent=victim) for _ in range(n)])
    v.reset(seed=0)
    rng = np.random.default_rng(0)
    acts = rng.uniform(v.single_action_space.low, v.single_action_space.high, (256, n, v.single_action_space.shape[0]))
    k = [0]

    def step():
        v.step(acts[k[0] % 256])
        k[0] += 1

    return timed(step, n, seconds)


def train_cmd(script, env_id, n, victim, iterations, num_steps, run_dir, update_threads=0):
    script = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), script)
    cmd = [
        sys.executable,
        script,
        "--env-id",
        env_id,
        "--opponent",
        victim,
        "--num-envs",
        str(n),
        "--num-steps",
        str(num_steps),
        "--total-timesteps",
        str(iterations * n * num_steps),
        "--checkpoint-every",
        "0",
        "--run-dir",
        run_dir,
        "--overwrite",
    ]
    return cmd + (["--update-threads", str(update_threads)] if update_threads else [])


def parse_train(stdout):
    """(SPS, rollout s, update s) of the last iteration line a training script printed."""
    sps = [int(x) for x in re.findall(r"SPS=(\d+)", stdout)]
    split = re.findall(r"rollout_time=([\d.]+) update_time=([\d.]+)", stdout)[-1]
    return sps[-1], float(split[0]), float(split[1])


def train_sps(script, env_id, n, victim, iterations, num_steps):
    """The script's SPS after its last iteration (its own count, from its start), that iteration's
    rollout and update seconds, the wall time and the peak RSS of the training subprocess."""
    cmd = train_cmd(script, env_id, n, victim, iterations, num_steps, f"/tmp/throughput-{os.getpid()}")
    start = time.perf_counter()
    out = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.perf_counter() - start
    if out.returncode:
        raise RuntimeError(f"training failed:\n{out.stderr[-2000:]}")
    sps, rollout, update = parse_train(out.stdout)
    peak_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    return {
        "sps": sps,
        "rollout_s": rollout,
        "update_s": update,
        "wall_s": wall,
        "peak_rss_mb": peak_mb,
        "hours_per_20M": 20e6 / sps / 3600,
    }


def concurrent_train_sps(script, k, env_id, n, victim, iterations, num_steps):
    """K runs of the script at once, each pinned to its share of the cores with as many update
    threads (as benchmarks/sweep.py runs them): their SPS, summed, and each run's."""
    cores = sorted(os.sched_getaffinity(0))
    share = max(1, len(cores) // k)
    procs = []
    for i in range(k):
        mine = cores[i * share : (i + 1) * share] if k * share <= len(cores) else cores
        cmd = train_cmd(script, env_id, n, victim, iterations, num_steps, f"/tmp/throughput-{os.getpid()}-{k}-{i}", share)
        procs.append(
            subprocess.Popen(
                cmd,
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                text=True,
                preexec_fn=lambda c=mine: os.sched_setaffinity(0, c),
            )
        )
    per_run = []
    for p in procs:
        stdout, stderr = p.communicate()
        if p.returncode:
            raise RuntimeError(f"training failed:\n{stderr[-2000:]}")
        per_run.append(parse_train(stdout)[0])
    return {"k": k, "cores_per_run": share, "aggregate_sps": sum(per_run), "per_run_sps": per_run}


def untrained_victim(env_id: str) -> str:
    """Path of a freshly initialised victim checkpoint for env_id (written to a temp folder)."""
    import tempfile

    from envs.policy import Policy, save_policy
    from envs.scene import ACT_DIM, ACTION_BOUND

    game = envs.game_class(env_id)
    seat = game.victim
    act_dim = ACT_DIM[game.morphologies[seat]]
    path = os.path.join(tempfile.mkdtemp(prefix="throughput-"), "untrained.pt")
    save_policy(
        path,
        Policy(game.obs_dim, act_dim),
        env_id=env_id,
        seat=f"agent{seat}",
        action_bound=ACTION_BOUND[game.morphologies[seat]],
        training={"script": "benchmarks/throughput.py"},
    )
    return path


def main(args):
    r = {
        "env_id": args.env_id,
        "num_envs": args.num_envs,
        "threads": args.threads or os.cpu_count(),
        "victim": args.victim,
        "cpu_count": os.cpu_count(),
    }
    if args.victim == "untrained":
        args.victim = untrained_victim(args.env_id)
    runs = []
    for _ in range(max(1, args.repeats)):
        env, physics = env_and_physics_sps(args.env_id, args.num_envs, args.threads, args.victim, args.seconds)
        naive = naive_env_sps(args.env_id, args.num_envs, args.victim, args.seconds)
        runs.append({"env_sps": env, "physics_sps": physics, "naive_env_sps": naive})
    for k in ("env_sps", "physics_sps", "naive_env_sps"):
        r[k] = float(np.median([x[k] for x in runs]))
    # ratios: the median of each repeat's ratio (numerator and denominator from the same repeat)
    r["env_sps / physics_sps"] = float(np.median([x["env_sps"] / x["physics_sps"] for x in runs]))
    r["env_sps / naive_env_sps"] = float(np.median([x["env_sps"] / x["naive_env_sps"] for x in runs]))
    r["repeats"] = runs
    if args.train_iterations:
        r["train"] = {}
        for script in args.scripts:
            t = train_sps(script, args.env_id, args.num_envs, args.victim, args.train_iterations, args.num_steps)
            t["sps / physics_sps"] = t["sps"] / r["physics_sps"]
            t["rollout_sps"] = args.num_envs * args.num_steps / t["rollout_s"]  # last iteration
            r["train"][script] = t
        r["concurrent"] = [
            concurrent_train_sps(
                args.scripts[-1], k, args.env_id, args.num_envs, args.victim, args.train_iterations, args.num_steps
            )
            for k in args.concurrent
        ]
    if args.sweep:
        r["sweep"] = [
            {"num_envs": n, "threads": t, "env_sps": env_sps(args.env_id, n, t, args.victim, args.seconds)}
            for t in (1, 2)
            for n in (1, 2, 4, 8, 16, 32, 64)
        ]
    for k, v in r.items():
        if k not in ("sweep", "repeats", "train", "concurrent"):
            print(f"{k:28s} {v:.3f}" if isinstance(v, float) else f"{k:28s} {v}")
    for script, t in r.get("train", {}).items():
        print(
            f"train {script:26s} sps {t['sps']:5d}  / physics {t['sps / physics_sps']:.2f}  rollout {t['rollout_s']:.2f} s"
            f"  update {t['update_s']:.2f} s  20M steps: {t['hours_per_20M']:.2f} h  peak {t['peak_rss_mb']:.0f} MB"
        )
    for c in r.get("concurrent", []):
        print(
            f"concurrent K={c['k']} ({c['cores_per_run']} core(s) each) aggregate sps {c['aggregate_sps']}"
            f"  per run {c['per_run_sps']}"
        )
    for row in r.get("sweep", []):
        print(f"sweep N={row['num_envs']:3d} threads={row['threads']} env_sps={row['env_sps']:.0f}")
    if args.json:
        tmp = args.json + ".tmp"
        with open(tmp, "w") as f:
            json.dump(r, f, indent=2)
        os.replace(tmp, args.json)
    return r


if __name__ == "__main__":
    main(tyro.cli(Args))
