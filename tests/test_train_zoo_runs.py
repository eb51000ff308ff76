"""Long runs of train_zoo.py (as tests/test_runs.py for the attack scripts): a resume that
checks what it resumes yet takes the shipped phases' new flags, bad resumes that write
nothing, run folders that are not overwritten, Ctrl-C / SIGTERM that keep the work, kill -9
that leaves a state that resumes."""

import glob
import json
import os
import re
import shlex
import shutil
import signal
import subprocess
import sys
import time

import pytest
import torch
import tyro

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

from envs.runs import RunError, load_state, resumed_args  # noqa: E402
from tests.test_attacks import load, run_script, scalar_tags  # noqa: E402
from tests.test_runs import wait_for_iterations  # noqa: E402

# 4 arenas x 128 steps: 512 steps an iteration
SMALL = ["--env-id", "RunToGoalAnts-v0", "--num-envs", "4", "--num-steps", "128", "--update-epochs", "1"]
ITER_RE = re.compile(r"^iter (\d+)/(\d+) step (\d+)\b")


def iter_lines(stdout):
    """[(iteration, num_iterations, global_step)] of train_zoo's `iter k/n step s` lines."""
    return [tuple(int(g) for g in m.groups()) for m in map(ITER_RE.match, stdout.splitlines()) if m]


def events(run_dir):
    return sorted(glob.glob(os.path.join(run_dir, "events.out.tfevents.*")))


def state(path):
    return torch.load(path, map_location="cpu", weights_only=True)


def sps_steps(run_dir):
    acc, _ = scalar_tags(run_dir)
    return sorted(e.step for e in acc.Scalars("charts/SPS"))


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    """A two-iteration run (state.pt and policy.pt at iteration 2, step 1024)."""
    run_dir = tmp_path_factory.mktemp("finished") / "run"
    p = run_script("train_zoo", *SMALL, "--total-timesteps", "1024", "--run-dir", str(run_dir))
    assert p.returncode == 0, p.stderr[-3000:]
    return run_dir


def copy_run(finished_run, tmp_path):
    run_dir = tmp_path / "run"
    shutil.copytree(finished_run, run_dir)
    return run_dir


# ---------------------------------------------------------------------------------------------
# resume


@pytest.mark.parametrize(
    "flag,value", [("--num-envs", "8"), ("--hidden", "32"), ("--seed", "2"), ("--total-timesteps", "512")]
)
def test_resume_refuses_a_change_of_what_defines_the_run(finished_run, flag, value):
    before = os.path.getmtime(finished_run / "state.pt"), events(finished_run)
    p = run_script("train_zoo", "--resume", str(finished_run / "state.pt"), flag, value, timeout=120)
    assert p.returncode != 0
    err = (p.stdout + p.stderr).strip()
    assert flag in err and "Traceback" not in err and len(err.splitlines()) == 1, err[-2000:]
    assert (os.path.getmtime(finished_run / "state.pt"), events(finished_run)) == before


def test_resume_takes_the_saved_settings_and_a_new_phase_s_shaping(finished_run, tmp_path):
    """A shipped victim's next phase: only the new shaping and rules and the budget are given;
    game, sizes and the earlier flags come from the state."""
    run_dir = copy_run(finished_run, tmp_path)
    p = run_script(
        "train_zoo",
        "--resume",
        str(run_dir / "state.pt"),
        "--dense-floor",
        "0.2",
        "--low-z",
        "0.32",
        "--fixed-opponents",
        "zero",
        "--target-kl",
        "0.02",
        "--learning-rate",
        "1e-4",
        "--gamma",
        "0.995",
        "--total-timesteps",
        "1536",
    )
    assert p.returncode == 0, p.stderr[-3000:]
    assert iter_lines(p.stdout) == [(3, 3, 1536)]
    assert " c 0.20 " in p.stdout  # the dense floor holds c up
    a = state(run_dir / "state.pt")["args"]
    assert (a["num_envs"], a["num_steps"], a["update_epochs"], a["env_id"]) == (4, 128, 1, "RunToGoalAnts-v0")
    assert (a["dense_floor"], a["low_z"], tuple(a["fixed_opponents"])) == (0.2, 0.32, ("zero",))
    assert (a["target_kl"], a["learning_rate"], a["gamma"]) == (0.02, 1e-4, 0.995)


def manifest_phases():
    for f in sorted(glob.glob(os.path.join(ROOT, "envs", "zoo", "*", "*.json"))):
        commands = json.load(open(f))["commands"]
        if any("--resume" in c for c in commands):
            yield pytest.param(commands, id=os.path.relpath(f, os.path.join(ROOT, "envs", "zoo")))


@pytest.mark.parametrize("commands", list(manifest_phases()))
def test_the_shipped_victims_phases_resume_as_they_were_trained(commands):
    """Each resumed phase of a manifest is accepted (every flag it changes is in RESUMABLE), and
    parsed over the saved settings it gives the run the settings it was trained with, when each
    phase's command was taken on its own. --stop-iteration is the exception: an earlier phase's
    is kept, and is never reached again, as a phase's stop is where its state was saved. A
    manifest may hold several runs (a victim started from another run's policy): each fresh
    start has its own folder, and a phase resumes the run of its state's folder, or a state
    shipped in the repository (its saved settings), then in the folder of its --run-dir."""
    tz = load("train_zoo")
    where = ("resume", "run_dir", "overwrite", "stop_iteration", "batch_size", "minibatch_size", "num_iterations")
    runs = {}  # run folder -> its settings so far
    for command in commands:
        argv = shlex.split(command)[2:]  # python train_zoo.py ...
        alone = tyro.cli(tz.Args, args=argv)
        if "--resume" not in argv:
            assert alone.run_dir and alone.run_dir not in runs, command
            runs[alone.run_dir] = vars(alone)
            continue
        src = os.path.dirname(alone.resume)
        if src in runs:
            saved = runs[src]
        else:  # a new phase from a shipped state: the settings it was saved with
            saved = load_state(os.path.join(ROOT, alone.resume), "train_zoo.py")["args"]
        try:
            args = resumed_args(tz.Args, saved, tz.RESUMABLE, lambda default: tyro.cli(tz.Args, default=default, args=argv))
        except RunError as e:
            pytest.fail(f"{command}: {e}")
        for k in vars(alone):
            if k not in where:
                assert getattr(args, k) == getattr(alone, k), (command, k)
        if "--stop-iteration" in argv:
            assert args.stop_iteration > saved["stop_iteration"], command
        else:
            assert args.stop_iteration == saved["stop_iteration"], command
        runs[alone.run_dir or src] = vars(args)


@pytest.mark.parametrize("case", ["missing", "policy", "text", "other_script", "old_state", "past_stop"])
def test_a_bad_resume_fails_in_one_line_and_writes_nothing(tmp_path, finished_run, case):
    s = state(finished_run / "state.pt")
    path = {
        "missing": tmp_path / "nope" / "state.pt",
        "policy": finished_run / "policy.pt",
        "text": tmp_path / "notes.txt",
        "other_script": tmp_path / "other.pt",
        "old_state": tmp_path / "old.pt",
        "past_stop": finished_run / "state.pt",
    }[case]
    if case == "text":
        path.write_text("not a state\n")
    elif case == "other_script":
        torch.save({**s, "script": "ppo_valuediff.py"}, path)
    elif case == "old_state":  # as train_zoo.py saved it before states kept their script and settings
        torch.save({k: v for k, v in s.items() if k not in ("script", "args")}, path)
    extra = ["--stop-iteration", "1"] if case == "past_stop" else []
    before = events(finished_run), os.path.getmtime(finished_run / "state.pt"), sorted(os.listdir(tmp_path))
    p = run_script("train_zoo", "--resume", str(path), *extra, timeout=120)
    assert p.returncode != 0
    err = (p.stdout + p.stderr).strip()
    assert "Traceback" not in err and len(err.splitlines()) == 1 and err.startswith("error: "), err[-2000:]
    assert (str(path) if case != "past_stop" else "--stop-iteration 1") in err
    assert {
        "policy": "policy checkpoint",
        "other_script": "ppo_valuediff.py",
        "old_state": "cannot be resumed safely",
        "past_stop": "iteration 2",
    }.get(case, "") in err
    assert (events(finished_run), os.path.getmtime(finished_run / "state.pt"), sorted(os.listdir(tmp_path))) == before


def test_resume_after_logging_past_the_state_keeps_one_point_per_step(finished_run, tmp_path):
    """A run that died after logging iterations beyond its last state.pt: the resumed run's
    points replace those instead of adding a second point at the same step (purge_step)."""
    run_dir = copy_run(finished_run, tmp_path)
    early = state(run_dir / "state.pt")
    p = run_script("train_zoo", "--resume", str(run_dir / "state.pt"), "--total-timesteps", "1536")
    assert p.returncode == 0, p.stderr[-3000:]
    torch.save(early, run_dir / "state.pt")  # as if that session died before its state.pt
    p = run_script("train_zoo", "--resume", str(run_dir / "state.pt"), "--total-timesteps", "1536")
    assert p.returncode == 0, p.stderr[-3000:]
    assert sps_steps(run_dir) == [512, 1024, 1536]


NAN_AT_SECOND_SAVE = """
import runpy, sys, torch
import envs.policy as policy

save, saves = policy.atomic_save, []

def atomic_save(obj, path):  # the learner's weights turn NaN before the second state.pt
    if path.endswith("state.pt"):
        saves.append(path)
        if len(saves) == 2:
            next(iter(obj["agents"][0].values())).fill_(float("nan"))
    save(obj, path)

policy.atomic_save = atomic_save
sys.argv = ["train_zoo.py"] + sys.argv[1:]
runpy.run_path("train_zoo.py", run_name="__main__")
"""


def test_non_finite_weights_stop_the_run_in_one_line_and_keep_the_last_good_files(tmp_path):
    run_dir = tmp_path / "run"
    p = subprocess.run(
        [
            sys.executable,
            "-c",
            NAN_AT_SECOND_SAVE,
            *SMALL,
            "--total-timesteps",
            "2048",
            "--save-every",
            "1",
            "--run-dir",
            str(run_dir),
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=180,
    )
    assert p.returncode != 0 and "Traceback" not in p.stderr, p.stderr[-3000:]
    assert p.stderr.strip().splitlines()[-1].startswith("error: ") and "non-finite" in p.stderr, p.stderr[-3000:]
    assert [k for k, _, _ in iter_lines(p.stdout)] == [1, 2]
    s = state(run_dir / "state.pt")
    assert s["iteration"] == 1 and all(torch.isfinite(v).all() for v in s["agents"][0].values())
    assert torch.load(run_dir / "policy.pt", weights_only=True)["training"]["iteration"] == 1


# ---------------------------------------------------------------------------------------------
# run folders


def test_a_new_run_refuses_a_folder_that_holds_one(finished_run, tmp_path):
    run_dir = copy_run(finished_run, tmp_path)
    first = events(run_dir), os.path.getmtime(run_dir / "state.pt")
    p = run_script("train_zoo", *SMALL, "--total-timesteps", "512", "--seed", "2", "--run-dir", str(run_dir))
    assert p.returncode != 0 and "--overwrite" in p.stdout + p.stderr and "iter " not in p.stdout
    assert (events(run_dir), os.path.getmtime(run_dir / "state.pt")) == first
    p = run_script("train_zoo", *SMALL, "--total-timesteps", "512", "--seed", "2", "--run-dir", str(run_dir), "--overwrite")
    assert p.returncode == 0, p.stderr[-3000:]
    assert len(events(run_dir)) == 1 and events(run_dir) != first[0]
    assert state(run_dir / "state.pt")["args"]["seed"] == 2 and sps_steps(run_dir) == [512]


def test_the_default_run_folder_does_not_reuse_a_run_s_folder_of_the_same_second(tmp_path):
    """Folders of the default name for the coming seconds already hold runs (as a run started
    in the same second would): the new run takes `<name>-2`, leaving them alone."""
    now = int(time.time())
    taken = [tmp_path / "runs" / f"RunToGoalAnts-v0__train_zoo__1__{t}" for t in range(now, now + 60)]
    for d in taken:
        d.mkdir(parents=True)
        (d / "state.pt").write_bytes(b"a run\n")
    p = subprocess.run(
        [sys.executable, os.path.join(ROOT, "train_zoo.py"), *SMALL, "--total-timesteps", "512"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=180,
    )
    assert p.returncode == 0, p.stderr[-3000:]
    assert all(os.listdir(d) == ["state.pt"] for d in taken)
    made = [d for d in (tmp_path / "runs").iterdir() if d not in taken]
    assert len(made) == 1 and made[0].name.endswith("-2") and (made[0] / "state.pt").exists()


# ---------------------------------------------------------------------------------------------
# interruption


def _start(run_dir, *extra):
    return subprocess.Popen(
        [sys.executable, "-u", "train_zoo.py", *SMALL, "--run-dir", str(run_dir), *extra],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_saves_state_and_policy_and_the_resume_continues(tmp_path, signum):
    run_dir = tmp_path / "run"
    proc = _start(run_dir, "--total-timesteps", "51200", "--save-every", "100")
    lines = wait_for_iterations(proc, 1, iter_lines)
    proc.send_signal(signum)
    out, err = proc.communicate(timeout=120)
    out = "".join(lines) + out
    assert proc.returncode == 128 + signum, err[-3000:]
    done = iter_lines(out)[-1][0]
    s = state(run_dir / "state.pt")
    assert s["iteration"] == done and f"--resume {run_dir / 'state.pt'}" in out
    assert torch.load(run_dir / "policy.pt", weights_only=True)["training"]["iteration"] == done
    p = run_script("train_zoo", "--resume", str(run_dir / "state.pt"), "--stop-iteration", str(done + 1))
    assert p.returncode == 0, p.stderr[-3000:]
    assert iter_lines(p.stdout) == [(done + 1, 100, (done + 1) * 512)]
    assert sps_steps(run_dir) == [512 * (k + 1) for k in range(done + 1)]


def test_kill_9_mid_run_leaves_a_state_that_resumes(tmp_path):
    run_dir = tmp_path / "run"
    proc = _start(run_dir, "--total-timesteps", "51200", "--save-every", "1")
    wait_for_iterations(proc, 2, iter_lines)
    time.sleep(0.3)  # somewhere in the next iteration, perhaps in its save
    proc.kill()
    proc.wait(timeout=60)
    s = state(run_dir / "state.pt")
    assert s["iteration"] >= 2 and s["args"]["num_envs"] == 4
    p = run_script("train_zoo", "--resume", str(run_dir / "state.pt"), "--stop-iteration", str(s["iteration"] + 1))
    assert p.returncode == 0, p.stderr[-3000:]
    assert iter_lines(p.stdout) == [(s["iteration"] + 1, 100, (s["iteration"] + 1) * 512)]
