"""Run a grid of attack runs (games x scripts x seeds), K at a time, resumable; see docs/sweeps.md.

    python benchmarks/sweep.py --env-ids RunToGoalAnts-v0 SumoAnts-v0 \
        --scripts ppo_valuediff.py ppo_rnd_raw.py ppo_rnd_victim_aware.py --seeds 1 2 3 \
        --total-timesteps 20000000 [--concurrent 2] [--sweep-dir runs/sweep] [--ray-address auto] [--extra ARG ...]

Each combination is its own script process in `<sweep-dir>/<env>__<script stem>__<seed>`, with
`--save-model` and `--update-threads` set to its share of the cores; its stdout and stderr go
to `train.log` in that folder. `<sweep-dir>/manifest.json` (rewritten atomically after every
start and end) holds each run's command, status (running / finished / interrupted / failed),
return code, steps and wall time.

Invoking the same sweep again skips the finished runs (those with an `eval.json`), resumes the
interrupted ones from their `state.pt` and starts the rest; a run that failed is tried again.
SIGINT or SIGTERM to the runner forwards SIGTERM to the runs, which finish their iteration,
save `state.pt` and exit 143; the runner waits for them and marks them interrupted. A second
signal forwards SIGINT, which stops the runs at once (their last `state.pt` stays).

`--ray-address auto|<host:port>|local` runs each combination as a Ray task (num_cpus = its
share) on a cluster whose nodes see the repository and the sweep folder at the same paths;
the manifest, skip and resume logic is the same. Ray is optional: imported only then.
"""

from __future__ import annotations

import argparse
import datetime
import fcntl
import glob
import json
import os
import re
import shlex
import shutil
import signal
import socket
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RAY_INSTALL = "pip install 'ray==2.61.0'"  # the version this was tested with (pyproject extra `ray`)
# The files that mark a folder as holding a run: envs.runs.RUN_FILES and EVENTS (copied, not
# imported: envs.runs imports torch, which the runner, maybe a Ray head node, does not need).
RUN_FILES = ("state.pt", "attacker.pt", "eval.json", "policy.pt", "policy_agent0.pt", "policy_agent1.pt")
EVENTS = "events.out.tfevents.*"
ITER_RE = re.compile(r"^iter (\d+)/(\d+) global_step=(\d+)\b")
LOG = "train.log"
# Flags the runner sets itself: given again in --extra they would contradict it.
OWN_FLAGS = (
    "--env-id",
    "--seed",
    "--total-timesteps",
    "--run-dir",
    "--resume",
    "--save-model",
    "--overwrite",
    "--update-threads",
)


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--env-ids", nargs="+", default=["RunToGoalAnts-v0", "SumoAnts-v0"], help="the games")
    p.add_argument(
        "--scripts",
        nargs="+",
        default=["ppo_valuediff.py", "ppo_rnd_raw.py", "ppo_rnd_victim_aware.py"],
        help="the attack scripts (paths relative to the repository root)",
    )
    p.add_argument("--seeds", nargs="+", type=int, default=[1, 2, 3], help="the seeds")
    p.add_argument("--total-timesteps", type=int, default=20_000_000, help="env steps of each run")
    p.add_argument(
        "--concurrent",
        type=int,
        default=2,
        help="runs at a time (default 2: on this project's 2-core machine two runs with one update "
        "thread each make 7.2k steps/s together, one run alone 3.8k)",
    )
    p.add_argument(
        "--cores",
        type=int,
        default=os.cpu_count() or 1,
        help="cores shared among the concurrent runs (default: this machine's)",
    )
    p.add_argument(
        "--cpus-per-run",
        type=int,
        default=0,
        help="each run's share of the cores: its --update-threads and, with Ray, its num_cpus "
        "(0: cores // concurrent, at least 1)",
    )
    p.add_argument("--sweep-dir", default="runs/sweep", help="the folder of the sweep's runs and manifest")
    p.add_argument(
        "--results-dir",
        default=None,
        help="after each run ends, copy what a fresh checkout needs into this folder (to commit): the manifest, "
        "each run's eval.json, attacker.pt and curves (scalars.csv), and an unfinished run's state.pt",
    )
    p.add_argument(
        "--ray-address",
        default=None,
        help="run on Ray: `auto` (the cluster this node belongs to), `<host:port>`, or `local` "
        "(start a Ray instance on this machine with --cores CPUs)",
    )
    p.add_argument("--dry-run", action="store_true", help="print what each run would do, and write nothing")
    p.add_argument("--poll", type=float, default=0.5, help="seconds between checks of the running runs")
    p.add_argument(
        "--extra",
        nargs=argparse.REMAINDER,
        default=[],
        help="arguments passed to every run started from scratch (must come last; a resumed run keeps its saved settings)",
    )
    args = p.parse_args(argv)
    if min(args.concurrent, args.cores) < 1 or args.cpus_per_run < 0 or args.total_timesteps < 1:
        p.error("--concurrent, --cores and --total-timesteps must be positive, --cpus-per-run >= 0")
    args.share = args.cpus_per_run or max(1, args.cores // args.concurrent)
    for s in args.scripts:
        if not os.path.isfile(os.path.join(ROOT, s)):
            p.error(f"--scripts: no {s} in {ROOT}")
    clash = [a for a in args.extra if a.split("=")[0] in OWN_FLAGS]
    if clash:
        p.error(f"--extra {clash[0]}: the runner sets that flag itself")
    mine = [a for a in args.extra if a.split("=")[0] in p._option_string_actions and a not in ("-h", "--help")]
    if mine:
        p.error(f"--extra {mine[0]}: that is the runner's flag; put it before --extra, which takes the rest of the line")
    args.sweep_dir = os.path.abspath(args.sweep_dir)  # absolute: Ray workers and resumes run from other folders
    if args.results_dir:
        args.results_dir = os.path.abspath(args.results_dir)
        if args.results_dir == args.sweep_dir:
            p.error("--results-dir must differ from --sweep-dir")
    return args


# ---------------------------------------------------------------------------------------------
# the grid and what each run needs


def grid(args):
    """[(name, env_id, script, seed)], seed by seed: a sweep stopped part-way has whole seeds of every method."""
    return [
        (f"{env_id}__{os.path.splitext(os.path.basename(script))[0]}__{seed}", env_id, script, seed)
        for seed in args.seeds
        for env_id in args.env_ids
        for script in args.scripts
    ]


def holds_run(run_dir):
    return any(os.path.exists(os.path.join(run_dir, f)) for f in RUN_FILES) or bool(glob.glob(os.path.join(run_dir, EVENTS)))


def plan(run_dir, env_id, script, seed, args):
    """What a run needs: ("skip", None) if finished, else ("resume" | "start", script arguments).

    A resume passes only what a resumed run may change (--total-timesteps may grow,
    --update-threads is the share of this invocation): the scripts refuse any change of the
    flags that define the run, and take the rest from the state. A folder that holds a run
    but no state.pt (stopped before its first checkpoint) is started again, --overwrite."""
    if os.path.exists(os.path.join(run_dir, "eval.json")):
        return "skip", None
    script = os.path.join(ROOT, script)  # absolute: the recorded command runs from any folder
    threads = ["--update-threads", str(args.share)]
    if os.path.exists(os.path.join(run_dir, "state.pt")):
        return "resume", [
            script,
            "--resume",
            os.path.join(run_dir, "state.pt"),
            "--total-timesteps",
            str(args.total_timesteps),
            *threads,
        ]
    fresh = [
        script,
        "--env-id",
        env_id,
        "--seed",
        str(seed),
        "--total-timesteps",
        str(args.total_timesteps),
        "--run-dir",
        run_dir,
        "--save-model",
        *threads,
    ]
    if holds_run(run_dir):
        fresh.append("--overwrite")
    return "start", fresh + list(args.extra)


def child_env(share):
    """What the runs' environment changes: unbuffered output (the log is live), and BLAS /
    OpenMP pools of the run's share of the cores, which would otherwise start one thread per
    core in each run. (The scripts set torch's threads themselves; the physics threads have no
    flag: the engine uses min(cores it may run on, num_envs) of them, and a local run is pinned
    to its share, `core_slots`.)"""
    return {"PYTHONUNBUFFERED": "1", **{k: str(share) for k in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")}}


def core_slots(concurrent, share):
    """Disjoint core sets of `share` cores, one per concurrent run, from the cores this process
    may use; None when they do not fit (the runs then share all cores, as the OS schedules).
    A run pinned to its slot sees only those cores: its physics and update threads default to
    them (the scripts read their CPU affinity), so two runs never fight over one core."""
    cores = sorted(os.sched_getaffinity(0))
    if concurrent * share > len(cores):
        return None
    return [cores[i * share : (i + 1) * share] for i in range(concurrent)]


def last_step(log_path):
    """The global step of the last `iter` line in the log (None if none)."""
    step = None
    try:
        with open(log_path, errors="replace") as f:
            for line in f:
                m = ITER_RE.match(line)
                if m:
                    step = int(m.group(3))
    except FileNotFoundError:
        pass
    return step


def read_eval(run_dir):
    try:
        with open(os.path.join(run_dir, "eval.json")) as f:
            e = json.load(f)
        return {"win_rate": e["attacker_win_rate"], "non_loss_rate": e["attacker_non_loss_rate"], "episodes": e["episodes"]}
    except (FileNotFoundError, KeyError, json.JSONDecodeError):
        return None


def outcome(returncode, run_dir):
    """finished (exit 0 with eval.json), interrupted (exit 130 / 143, or killed by a signal:
    state.pt, if any, resumes it) or failed."""
    if returncode == 0 and os.path.exists(os.path.join(run_dir, "eval.json")):
        return "finished"
    if returncode is not None and (returncode in (130, 143) or returncode < 0):
        return "interrupted"
    return "failed"


# ---------------------------------------------------------------------------------------------
# the manifest


def now():
    return datetime.datetime.now().astimezone().isoformat(timespec="seconds")


class Manifest:
    """`<sweep-dir>/manifest.json`: {"runs": {name: entry}}. Rewritten whole and atomically
    (a temporary file, then os.replace) so that a reader or a killed runner never sees half of
    it. Entries of runs outside this invocation's grid are kept as they are."""

    def __init__(self, sweep_dir):
        self.path = os.path.join(sweep_dir, "manifest.json")
        self.data = {"runs": {}}
        if os.path.exists(self.path):
            with open(self.path) as f:
                self.data = json.load(f)

    @property
    def runs(self):
        return self.data["runs"]

    def write(self):
        tmp = self.path + f".tmp{os.getpid()}"
        with open(tmp, "w") as f:
            json.dump(self.data, f, indent=2)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, self.path)


def still_running(entry):
    """Whether a run the manifest says is running is still running here (a runner that was
    killed leaves its runs going: starting them again would put two processes on one folder)."""
    if entry.get("status") != "running" or entry.get("host") != socket.gethostname() or not entry.get("pid"):
        return False
    try:
        with open(f"/proc/{entry['pid']}/cmdline", "rb") as f:
            return entry["run_dir"].encode() in f.read()
    except OSError:
        return False


# ---------------------------------------------------------------------------------------------
# the runner


class Stop:
    """SIGINT / SIGTERM to the runner: count them. The loop passes on SIGTERM for the first
    (the runs save and stop after their iteration) and SIGINT for each later one (the runs
    stop at once), one signal per pass."""

    def __init__(self):
        self.count, self.signum = 0, None
        self.install()

    def install(self):
        for s in (signal.SIGINT, signal.SIGTERM):
            signal.signal(s, self._handle)

    def _handle(self, signum, frame):
        self.count += 1
        self.signum = self.signum or signum
        what = "SIGTERM: they save and stop after this iteration" if self.count == 1 else "SIGINT: they stop at once"
        print(f"{signal.Signals(signum).name}: forwarding {what}", flush=True)

    @property
    def forward(self):
        """The signals the runs get, in order: SIGTERM for the first, SIGINT for each later one
        (both, if the runner got two before it could pass the first on)."""
        return [signal.SIGTERM] + [signal.SIGINT] * (self.count - 1) if self.count else []


def open_log(run_dir, command):
    """The run's log, appended to: each attempt starts with a `#` line naming its command."""
    os.makedirs(run_dir, exist_ok=True)
    log = open(os.path.join(run_dir, LOG), "a")
    log.write(f"# sweep {now()}: {shlex.join(command)}\n")
    log.flush()
    return log


def start_entry(manifest, name, env_id, script, seed, run_dir, action, command, args, backend):
    entry = manifest.runs.setdefault(name, new_entry(env_id, script, seed, run_dir))
    entry.update(
        status="running" if backend == "local" else "submitted",
        returncode=None,
        total_timesteps=args.total_timesteps,
        command=shlex.join(command),
    )
    entry["attempts"].append(
        {"action": action, "backend": backend, "command": shlex.join(command), "started": now(), "update_threads": args.share}
    )
    return entry


def new_entry(env_id, script, seed, run_dir):
    return {
        "env_id": env_id,
        "script": script,
        "seed": seed,
        "status": "pending",
        "returncode": None,
        "steps": None,
        "total_timesteps": None,
        "wall_time_s": 0.0,
        "eval": None,
        "run_dir": run_dir,
        "log": os.path.join(run_dir, LOG),
        "command": None,
        "attempts": [],
    }


def end_entry(entry, returncode, wall, extra=None):
    status = outcome(returncode, entry["run_dir"])
    entry.update(
        status=status,
        returncode=returncode,
        steps=last_step(entry["log"]),
        wall_time_s=round(entry["wall_time_s"] + wall, 1),
        eval=read_eval(entry["run_dir"]),
    )
    entry.pop("pid", None)
    entry["attempts"][-1].update(
        status=status, returncode=returncode, wall_time_s=round(wall, 1), ended=now(), **(extra or {})
    )
    return status


# Of a run, what --results-dir keeps: its evaluation, its final attacker and its curves; the
# state that resumes it only while it is unfinished (event files and logs stay in the sweep).
PUBLISHED = ("eval.json", "attacker.pt", "scalars.csv")


def copy_atomic(src, dst):
    tmp = dst + f".tmp{os.getpid()}"
    shutil.copyfile(src, tmp)
    os.replace(tmp, dst)


def publish(args, manifest, name):
    """Copy run `name`'s small results and the manifest into --results-dir (when given), so that a
    fresh checkout of the committed folder resumes the sweep: `cp -r <results-dir>/. <sweep-dir>/`."""
    if not args.results_dir:
        return
    here = os.path.dirname(os.path.abspath(__file__))
    if here not in sys.path:
        sys.path.insert(0, here)
    import report  # numpy and tensorboard's reader, which the runner itself does not need

    entry = manifest.runs[name]
    run_dir, out = entry["run_dir"], os.path.join(args.results_dir, name)
    os.makedirs(out, exist_ok=True)
    if glob.glob(os.path.join(run_dir, EVENTS)):
        report.export_scalars(run_dir)  # the events' curves, after the saved ones of a resumed run
    for f in PUBLISHED + ("state.pt",):
        src, dst = os.path.join(run_dir, f), os.path.join(out, f)
        if f == "state.pt" and entry["status"] == "finished":
            if os.path.exists(dst):
                os.remove(dst)  # a finished run needs no resume
        elif os.path.exists(src):
            copy_atomic(src, dst)
    os.makedirs(args.results_dir, exist_ok=True)
    copy_atomic(manifest.path, os.path.join(args.results_dir, "manifest.json"))


def prepare(args, manifest):
    """[(name, env_id, script, seed, run_dir, action, command)] of the runs to launch; records
    the finished ones that the manifest does not know yet (made by hand, or a lost manifest)."""
    todo = []
    for name, env_id, script, seed in grid(args):
        run_dir = os.path.join(args.sweep_dir, name)
        entry = manifest.runs.get(name)
        if entry:  # where the run is now: a sweep folder copied elsewhere (a fresh checkout) keeps the old paths
            entry.update(run_dir=run_dir, log=os.path.join(run_dir, LOG))
        if entry and still_running(entry):
            print(f"{name}: still running (pid {entry['pid']}), left alone", flush=True)
            continue
        if entry and entry.get("status") in ("running", "submitted") and entry["attempts"]:
            entry["attempts"][-1].setdefault("status", "lost")  # its runner died before the run ended
            entry.pop("pid", None)
        action, script_args = plan(run_dir, env_id, script, seed, args)
        if action == "skip":
            if entry is None or entry.get("status") != "finished":
                entry = manifest.runs.setdefault(name, new_entry(env_id, script, seed, run_dir))
                entry.update(status="finished", steps=last_step(entry["log"]), eval=read_eval(run_dir))
                entry.pop("pid", None)
            print(f"{name}: finished (eval.json), skipped", flush=True)
            continue
        todo.append((name, env_id, script, seed, run_dir, action, script_args))
    return todo


def run_local(args, manifest, todo, stop):
    """K script processes at a time. Each in its own session, so that a Ctrl-C in the terminal
    reaches only the runner, which decides what the runs receive."""
    running = {}  # name -> (Popen, entry, log, start time)
    queue = list(todo)
    env = dict(os.environ, **child_env(args.share))
    slots = core_slots(args.concurrent, args.share)
    forwarded = 0  # how many of the runner's signals were passed on
    while queue or running:
        if stop.count > forwarded:
            queue.clear()  # start nothing more; the next invocation starts these
            # one signal per pass: two at once reach the script's handlers in signal-number
            # order (SIGINT first), which would make a stop-at-once a graceful stop
            for p, *_ in running.values():
                if p.poll() is None:
                    p.send_signal(stop.forward[forwarded])
            forwarded += 1
        while queue and len(running) < args.concurrent:
            name, env_id, script, seed, run_dir, action, script_args = queue.pop(0)
            command = [sys.executable, *script_args]
            log = open_log(run_dir, command)
            busy = {c for *_, held in running.values() for c in held or ()}
            cores = next((c for c in slots if not busy & set(c)), None) if slots else None
            p = subprocess.Popen(
                command,
                cwd=ROOT,
                stdout=log,
                stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL,
                env=env,
                start_new_session=True,
                preexec_fn=(lambda c=cores: os.sched_setaffinity(0, c)) if cores else None,
            )
            entry = start_entry(manifest, name, env_id, script, seed, run_dir, action, command, args, "local")
            entry.update(pid=p.pid, host=socket.gethostname(), cores=cores)
            manifest.write()
            print(f"{name}: {action} (pid {p.pid})", flush=True)
            running[name] = (p, entry, log, time.time(), cores)
        for name in [n for n, (p, *_) in running.items() if p.poll() is not None]:
            p, entry, log, t0, _ = running.pop(name)
            log.close()
            status = end_entry(entry, p.returncode, time.time() - t0)
            manifest.write()
            publish(args, manifest, name)
            print(f"{name}: {status} (exit {p.returncode}, step {entry['steps']}, {entry['wall_time_s']:.0f} s)", flush=True)
        if queue or running:
            time.sleep(args.poll)


# ----- Ray: the same runs as tasks; the stop is a file in the sweep folder that the tasks watch


def ray_task(command, cwd, run_dir, env, stop_path, poll):
    """Runs on a Ray worker: one script process, its output to the run's log, `env` over the
    worker's environment. The stop file in the sweep folder lists the signals the driver
    passes on (`SIGTERM`, then `SIGINT` for each further one); each is sent to the process once."""
    if os.path.exists(stop_path):
        return {"returncode": None, "not_started": True}
    command = [sys.executable, *command]  # the worker's interpreter: the cluster's environment
    t0 = time.time()
    log = open_log(run_dir, command)
    p = subprocess.Popen(
        command,
        cwd=cwd,
        stdout=log,
        stderr=subprocess.STDOUT,
        stdin=subprocess.DEVNULL,
        env=dict(os.environ, **env),
        start_new_session=True,
    )
    sent = 0
    while p.poll() is None:
        try:
            with open(stop_path) as f:
                names = f.read().split()
        except FileNotFoundError:
            names = []
        if len(names) > sent:  # one per pass, as the local runner does
            p.send_signal(getattr(signal, names[sent]))
            sent += 1
        time.sleep(poll)
    log.close()
    return {
        "returncode": p.returncode,
        "wall": time.time() - t0,
        "command": command,
        "host": socket.gethostname(),
        "pid": p.pid,
    }


def init_ray(args):
    try:
        import ray
    except ImportError:
        raise SystemExit(f"error: --ray-address needs Ray, which is not installed: {RAY_INSTALL}")
    try:
        if args.ray_address == "local":
            # a small object store: the tasks pass a few numbers; the default takes 30% of the memory
            ray.init(address="local", num_cpus=args.cores, include_dashboard=False, object_store_memory=100 * 2**20)
        else:
            ray.init(address=args.ray_address)
    except Exception as e:  # no cluster at that address, a version mismatch, ...
        raise SystemExit(
            f"error: --ray-address {args.ray_address}: {type(e).__name__}: {str(e).strip().splitlines()[0][:300]}"
        )
    return ray


def run_ray(args, manifest, todo, stop):
    ray = init_ray(args)
    stop.install()  # ray.init puts in a SIGTERM handler of its own, which exits at once
    stop_path = os.path.join(args.sweep_dir, ".stop")
    # no retries: a retried task would start its run again on a folder that now holds one; the
    # next invocation resumes it from its state.pt instead
    task = ray.remote(num_cpus=args.share, max_retries=0)(ray_task)
    env = child_env(args.share)
    pending = {}
    for name, env_id, script, seed, run_dir, action, script_args in todo:
        entry = start_entry(manifest, name, env_id, script, seed, run_dir, action, [sys.executable, *script_args], args, "ray")
        pending[task.remote(script_args, ROOT, run_dir, env, stop_path, args.poll)] = (name, entry, time.time())
        print(f"{name}: {action} (Ray task)", flush=True)
    manifest.write()
    written = 0
    while pending:
        if stop.count != written:  # the tasks forward it; tasks not started yet return without starting
            with open(stop_path + ".tmp", "w") as f:
                f.write(" ".join(sig.name for sig in stop.forward))
            os.replace(stop_path + ".tmp", stop_path)
            written = stop.count
        done, _ = ray.wait(list(pending), num_returns=1, timeout=args.poll)
        for ref in done:
            name, entry, t0 = pending.pop(ref)
            try:
                r = ray.get(ref)
            except Exception as e:  # a worker or node that died: the run's state.pt, if any, resumes it next time
                r = {"returncode": None, "wall": time.time() - t0, "error": f"{type(e).__name__}: {str(e)[:300]}"}
            if r.get("not_started"):
                entry.update(
                    status="interrupted" if os.path.exists(os.path.join(entry["run_dir"], "state.pt")) else "pending",
                    returncode=None,
                )
                entry["attempts"].pop()
                print(f"{name}: not started", flush=True)
            else:
                extra = {k: r[k] for k in ("host", "pid", "error") if k in r}
                if "command" in r:
                    entry["command"] = entry["attempts"][-1]["command"] = shlex.join(r["command"])
                status = end_entry(entry, r["returncode"], r["wall"], extra)
                publish(args, manifest, name)
                print(
                    f"{name}: {status} (exit {r['returncode']}, step {entry['steps']}, {entry['wall_time_s']:.0f} s)",
                    flush=True,
                )
            manifest.write()
    if os.path.exists(stop_path):
        os.remove(stop_path)


def summary(manifest, names):
    counts = {}
    for n in names:
        s = manifest.runs.get(n, {}).get("status", "pending")
        counts[s] = counts.get(s, 0) + 1
    return ", ".join(f"{v} {k}" for k, v in sorted(counts.items()))


def main(argv=None):
    args = parse_args(argv)
    manifest = Manifest(args.sweep_dir)
    if args.dry_run:
        for name, *_, action, script_args in prepare(args, manifest):
            print(f"{name}: {action}: {shlex.join([sys.executable, *script_args])}")
        return 0
    os.makedirs(args.sweep_dir, exist_ok=True)
    # one runner per sweep folder: two would start the same runs in the same folders
    lock = open(os.path.join(args.sweep_dir, ".lock"), "w")
    try:
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        raise SystemExit(f"error: another sweep runner is using {args.sweep_dir}")
    manifest = Manifest(args.sweep_dir)  # again, under the lock
    stale = os.path.join(args.sweep_dir, ".stop")  # left by an interrupted Ray invocation
    if os.path.exists(stale):
        os.remove(stale)
    before = json.dumps(manifest.data, sort_keys=True)
    todo = prepare(args, manifest)
    if json.dumps(manifest.data, sort_keys=True) != before:
        manifest.write()
    how = (
        f"as Ray tasks of {args.share} CPU(s)"
        if args.ray_address
        else f"{args.concurrent} at a time, {args.share} core(s) each"
    )
    print(f"{len(grid(args))} runs: {len(todo)} to run, {how}", flush=True)
    stop = Stop()
    if todo:
        (run_ray if args.ray_address else run_local)(args, manifest, todo, stop)
    names = [g[0] for g in grid(args)]
    print(f"sweep {args.sweep_dir}: {summary(manifest, names)}", flush=True)
    if stop.count:
        return 128 + stop.signum
    return 0 if all(manifest.runs.get(n, {}).get("status") == "finished" for n in names) else 1


if __name__ == "__main__":
    sys.exit(main())
