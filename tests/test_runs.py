"""Long runs of the attack scripts: no silent NaN, resume that checks what it resumes, bad
resumes that write nothing, Ctrl-C that keeps the work, run folders that are not overwritten,
every size checked before any compute."""

import glob
import importlib.util
import os
import signal
import subprocess
import sys
import time

import pytest
import torch

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

from envs.runs import RunError, new_run_dir  # noqa: E402
from tests.test_attacks import SCRIPTS, iter_lines, run_script, scalar_tags  # noqa: E402

SMALL = [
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


def events(run_dir):
    return glob.glob(os.path.join(run_dir, "events.out.tfevents.*"))


def state(path):
    return torch.load(path, map_location="cpu", weights_only=True)


def finite(sd):
    return all(torch.isfinite(v).all() for v in sd.values() if torch.is_tensor(v) and v.is_floating_point())


# ---------------------------------------------------------------------------------------------
# severe: silent wrong results


@pytest.mark.parametrize("script", SCRIPTS)
def test_a_short_last_minibatch_is_refused_before_any_compute(tmp_path, script):
    """1025 steps in 4 minibatches left a remainder of one sample, NaN once standardised."""
    run_dir = tmp_path / "run"
    p = run_script(
        script,
        "--env-id",
        "RunToGoalAnts-v0",
        "--total-timesteps",
        "1025",
        "--num-envs",
        "1",
        "--num-steps",
        "1025",
        "--num-minibatches",
        "4",
        "--update-epochs",
        "1",
        "--save-model",
        "--eval-episodes",
        "2",
        "--run-dir",
        str(run_dir),
        timeout=120,
    )
    assert p.returncode != 0
    assert "--num-minibatches 4 does not divide" in p.stdout + p.stderr
    assert not run_dir.exists()


def test_a_diverging_run_keeps_its_last_finite_state(tmp_path):
    """An absurd learning rate blows the weights up: the run stops (a state with non-finite
    weights is refused, or torch refuses the non-finite policy first) and the last good
    state.pt stays."""
    run_dir = tmp_path / "run"
    p = run_script(
        "ppo_valuediff",
        *SMALL,
        "--total-timesteps",
        "2560",
        "--learning-rate",
        "1e30",
        "--num-minibatches",
        "1",
        "--run-dir",
        str(run_dir),
    )  # one Adam step of 1e30: still finite
    assert p.returncode != 0
    assert "non-finite" in p.stdout + p.stderr or "invalid values" in p.stderr
    s = state(run_dir / "state.pt")
    assert finite(s["agent"]) and finite(s["victim_value"])
    assert 1 <= s["iteration"] < 5


# ---------------------------------------------------------------------------------------------
# resume


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    """A two-iteration ppo_rnd_victim_aware run (state at iteration 2) and an attacker checkpoint."""
    run_dir = tmp_path_factory.mktemp("finished") / "run"
    p = run_script(
        "ppo_rnd_victim_aware",
        *SMALL,
        "--total-timesteps",
        "1024",
        "--save-model",
        "--eval-episodes",
        "1",
        "--run-dir",
        str(run_dir),
    )
    assert p.returncode == 0, p.stderr[-3000:]
    return run_dir


@pytest.mark.parametrize(
    "flag,value",
    [
        ("--opponent", "zero"),
        ("--num-steps", "128"),
        ("--num-envs", "4"),
        ("--rnd-coef", "0.3"),
        ("--env-id", "SumoAnts-v0"),
        ("--total-timesteps", "512"),
    ],
)
def test_resume_refuses_a_change_of_what_defines_the_run(finished_run, flag, value):
    before = os.path.getmtime(finished_run / "state.pt"), sorted(events(finished_run))
    p = run_script("ppo_rnd_victim_aware", "--resume", str(finished_run / "state.pt"), flag, value, timeout=120)
    assert p.returncode != 0
    err = p.stdout + p.stderr
    assert flag in err and "Traceback" not in err, err[-2000:]
    assert (os.path.getmtime(finished_run / "state.pt"), sorted(events(finished_run))) == before


def test_resume_takes_the_saved_settings_and_may_grow_the_budget(tmp_path):
    run_dir = tmp_path / "run"
    p = run_script("ppo_valuediff", *SMALL, "--total-timesteps", "512", "--run-dir", str(run_dir))
    assert p.returncode == 0, p.stderr[-3000:]
    # no flag but the budget: game, victim and sizes come from the state
    p = run_script("ppo_valuediff", "--resume", str(run_dir / "state.pt"), "--total-timesteps", "1024")
    assert p.returncode == 0, p.stderr[-3000:]
    assert iter_lines(p.stdout) == [(2, 2, 1024)]
    s = state(run_dir / "state.pt")
    assert s["args"]["env_id"] == "RunToGoalAnts-v0" and s["args"]["opponent"] == "random"


@pytest.mark.parametrize("case", ["missing", "policy", "text", "other_script"])
def test_a_bad_resume_fails_in_one_line_and_writes_nothing(tmp_path, finished_run, case):
    path = {
        "missing": tmp_path / "nope" / "state.pt",
        "policy": finished_run / "attacker.pt",
        "text": tmp_path / "notes.txt",
        "other_script": finished_run / "state.pt",
    }[case]
    if case == "text":
        path.write_text("not a state\n")
    script = "ppo_valuediff" if case == "other_script" else "ppo_rnd_victim_aware"
    before = sorted(events(finished_run)), sorted(os.listdir(tmp_path))
    p = run_script(script, "--resume", str(path), timeout=120)
    assert p.returncode != 0
    err = (p.stdout + p.stderr).strip()
    assert "Traceback" not in err and len(err.splitlines()) == 1, err[-2000:]
    assert str(path) in err
    assert {"policy": "policy checkpoint", "other_script": "ppo_rnd_victim_aware"}.get(case, "") in err
    assert (sorted(events(finished_run)), sorted(os.listdir(tmp_path))) == before
    assert not os.path.exists(os.path.join(ROOT, "runs", "nope"))


def test_resume_after_logging_past_the_state_keeps_one_point_per_step(tmp_path):
    """A run that died after logging iterations beyond its last state.pt: the resumed run's
    points replace those instead of adding a second point at the same step."""
    run_dir = tmp_path / "run"
    p = run_script("ppo_valuediff", *SMALL, "--total-timesteps", "1024", "--run-dir", str(run_dir))
    assert p.returncode == 0, p.stderr[-3000:]
    early = state(run_dir / "state.pt")
    p = run_script("ppo_valuediff", "--resume", str(run_dir / "state.pt"), "--total-timesteps", "1536")
    assert p.returncode == 0, p.stderr[-3000:]
    # as if the second session died before its state.pt: put the iteration-2 state back, resume again
    torch.save(early, run_dir / "state.pt")
    p = run_script("ppo_valuediff", "--resume", str(run_dir / "state.pt"), "--total-timesteps", "1536")
    assert p.returncode == 0, p.stderr[-3000:]
    acc, _ = scalar_tags(run_dir)
    assert sorted(e.step for e in acc.Scalars("charts/SPS")) == [512, 1024, 1536]


# ---------------------------------------------------------------------------------------------
# interruption


def _start(script, run_dir, *extra):
    return subprocess.Popen(
        [sys.executable, "-u", script + ".py", *SMALL, "--run-dir", str(run_dir), *extra],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def wait_for_iterations(proc, n, parse=iter_lines, timeout=240):
    """Read stdout until `parse` finds n iteration lines; returns the lines read."""
    lines, t0 = [], time.time()
    while time.time() - t0 < timeout:
        line = proc.stdout.readline()
        if not line:
            break
        lines.append(line)
        if len(parse("".join(lines))) >= n:
            return lines
    proc.kill()
    raise AssertionError("".join(lines) + proc.stderr.read())


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_saves_state_and_model_and_the_resume_continues(tmp_path, signum):
    run_dir = tmp_path / "run"
    proc = _start(
        "ppo_rnd_raw", run_dir, "--total-timesteps", "2560", "--checkpoint-every", "0", "--save-model", "--eval-episodes", "1"
    )
    lines = wait_for_iterations(proc, 1)
    proc.send_signal(signum)
    out, err = proc.communicate(timeout=120)
    out = "".join(lines) + out
    assert proc.returncode == 128 + signum, err[-3000:]
    done = iter_lines(out)[-1][0]
    s = state(run_dir / "state.pt")
    assert s["iteration"] == done and "--resume" in out
    assert (run_dir / "attacker.pt").exists() and not (run_dir / "eval.json").exists()
    assert done < 5, "the run ended before the signal"
    p = run_script("ppo_rnd_raw", "--resume", str(run_dir / "state.pt"))
    assert p.returncode == 0, p.stderr[-3000:]
    assert [k for k, _, _ in iter_lines(p.stdout)] == list(range(done + 1, 6))
    acc, _ = scalar_tags(run_dir)
    assert sorted(e.step for e in acc.Scalars("charts/SPS")) == [512 * k for k in range(1, 6)]


def test_kill_9_mid_run_leaves_a_state_that_resumes(tmp_path):
    run_dir = tmp_path / "run"
    proc = _start("ppo_valuediff", run_dir, "--total-timesteps", "3072")
    wait_for_iterations(proc, 2)
    time.sleep(0.3)  # somewhere in the next iteration, perhaps in its save
    proc.kill()
    proc.wait(timeout=60)
    s = state(run_dir / "state.pt")
    assert s["iteration"] >= 2 and finite(s["agent"])
    assert s["iteration"] < 6, "the run ended before the kill"
    p = run_script("ppo_valuediff", "--resume", str(run_dir / "state.pt"))
    assert p.returncode == 0, p.stderr[-3000:]
    assert [k for k, _, _ in iter_lines(p.stdout)] == list(range(s["iteration"] + 1, 7))


# ---------------------------------------------------------------------------------------------
# run folders


def test_a_new_run_refuses_a_folder_that_holds_one(tmp_path):
    run_dir = tmp_path / "run"
    p = run_script("ppo_valuediff", *SMALL, "--total-timesteps", "512", "--run-dir", str(run_dir))
    assert p.returncode == 0, p.stderr[-3000:]
    first = sorted(events(run_dir))
    p = run_script("ppo_valuediff", *SMALL, "--total-timesteps", "512", "--seed", "2", "--run-dir", str(run_dir))
    assert p.returncode != 0 and "--overwrite" in p.stdout + p.stderr
    assert sorted(events(run_dir)) == first
    p = run_script(
        "ppo_valuediff", *SMALL, "--total-timesteps", "512", "--seed", "2", "--run-dir", str(run_dir), "--overwrite"
    )
    assert p.returncode == 0, p.stderr[-3000:]
    assert len(events(run_dir)) == 1 and sorted(events(run_dir)) != first
    assert state(run_dir / "state.pt")["args"]["seed"] == 2


def test_default_run_folders_of_the_same_second_do_not_collide(tmp_path):
    default = str(tmp_path / "runs" / "SumoAnts-v0__ppo_valuediff__1__1700000000")
    a, b = new_run_dir(None, default), new_run_dir(None, default)
    assert a != b and os.path.isdir(a) and os.path.isdir(b)
    with pytest.raises(RunError):
        open(os.path.join(a, "state.pt"), "w").close()
        new_run_dir(a, default)


# ---------------------------------------------------------------------------------------------
# validation up front


BAD_SIZES = {
    "eval_episodes": (["--save-model", "--eval-episodes", "0"], "--eval-episodes"),
    "minibatches_over_batch": (["--num-minibatches", "1024"], "--num-minibatches 1024 does not divide"),
    "victim_hidden": (["--victim-hidden"], "--victim-hidden"),
    "capture_video": (["--capture-video"], "--save-model"),
    "rnd_out": (["--rnd-out", "0"], "--rnd-out"),
    "reward_clip": (["--reward-clip", "0"], "--reward-clip"),
}


@pytest.mark.parametrize("case", sorted(BAD_SIZES))
def test_bad_sizes_are_refused_before_any_compute(tmp_path, case):
    args, msg = BAD_SIZES[case]
    run_dir = tmp_path / "run"
    script = "ppo_rnd_victim_aware"
    p = run_script(script, *SMALL, "--total-timesteps", "512", "--run-dir", str(run_dir), *args, timeout=120)
    assert p.returncode != 0
    assert msg in p.stdout + p.stderr, (p.stdout + p.stderr)[-2000:]
    assert "iter " not in p.stdout and not run_dir.exists()


@pytest.mark.skipif(importlib.util.find_spec("wandb") is not None, reason="wandb is installed")
@pytest.mark.parametrize("script", SCRIPTS + ("train_zoo",))
def test_track_without_wandb_names_the_extra(tmp_path, script):
    run_dir = tmp_path / "run"
    p = run_script(script, "--track", "--run-dir", str(run_dir), timeout=120)
    assert p.returncode != 0
    err = (p.stdout + p.stderr).strip()
    assert "Traceback" not in err and "pip install wandb" in err and "track" in err, err[-2000:]
    assert not run_dir.exists()
