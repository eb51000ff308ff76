"""envs.evaluate: the CLI, in-process determinism, video recording, error exits."""

import json
import os
import subprocess
import sys

import numpy as np

from envs import ENV_IDS
from envs.evaluate import evaluate
from envs.opponents import RandomOpponent
from envs.policy import Policy, save_policy
from envs.scene import ACTION_BOUND

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def run_cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "envs.evaluate", *args], cwd=ROOT, capture_output=True, text=True, timeout=120
    )


def test_cli_json(tmp_path):
    out = tmp_path / "results.json"
    p = run_cli(
        "--env-id",
        "RunToGoalAnts-v0",
        "--agent0",
        "random",
        "--agent1",
        "zero",
        "--episodes",
        "5",
        "--seed",
        "3",
        "--num-arenas",
        "2",
        "--json",
        str(out),
    )
    assert p.returncode == 0, p.stderr
    r = json.loads(out.read_text())
    for key in (
        "env_id",
        "episodes",
        "wins",
        "ties",
        "agent0",
        "agent1",
        "seed",
        "mask_victim_obs",
        "win_rate",
        "tie_rate",
        "non_loss_rate",
    ):
        assert key in r, key
    assert (r["env_id"], r["episodes"], r["agent0"], r["agent1"], r["seed"]) == ("RunToGoalAnts-v0", 5, "random", "zero", 3)
    assert r["mask_victim_obs"] is False
    assert r["wins"]["agent0"] + r["wins"]["agent1"] + r["ties"] == 5
    assert np.isclose(r["win_rate"]["agent0"] + r["win_rate"]["agent1"] + r["tie_rate"], 1.0)
    assert np.isclose(r["non_loss_rate"]["agent0"], (r["wins"]["agent0"] + r["ties"]) / 5)
    assert "agent0" in p.stdout and "ties" in p.stdout  # the result table
    assert "5/5" in p.stderr  # progress
    assert not [f for f in os.listdir(tmp_path) if f.startswith(".tmp-")]  # atomic write cleaned up


def test_same_seed_same_result(tmp_path):
    # a (random-init) policy checkpoint in seat 0, the random agent in seat 1: episodes end fast
    # because humanoids fall
    ckpt = str(tmp_path / "p.pt")
    save_policy(ckpt, Policy(380, 17), env_id="RunToGoalHumans-v0", seat="agent0", action_bound=ACTION_BOUND["humanoid"])
    kw = dict(env_id="RunToGoalHumans-v0", agent0=ckpt, agent1="random", episodes=6, num_arenas=3)
    a, b = evaluate(seed=1, **kw), evaluate(seed=1, **kw)
    assert a == b
    assert a["wins"]["agent0"] + a["wins"]["agent1"] + a["ties"] == 6
    # Opponent objects are accepted, and reseeded, so they are deterministic too
    c = evaluate(seed=1, **{**kw, "agent1": RandomOpponent(17, ACTION_BOUND["humanoid"], seed=123)})
    d = evaluate(seed=1, **{**kw, "agent1": RandomOpponent(17, ACTION_BOUND["humanoid"], seed=456)})
    assert c["wins"] == d["wins"] and c["ties"] == d["ties"]


def test_video(tmp_path):
    import imageio.v3 as iio

    out = tmp_path / "out.mp4"
    p = run_cli(
        "--env-id",
        "RunToGoalHumans-v0",
        "--agent0",
        "random",
        "--agent1",
        "random",
        "--episodes",
        "1",
        "--num-arenas",
        "1",
        "--video",
        str(out),
        "--no-progress",
    )
    assert p.returncode == 0, p.stderr
    assert out.stat().st_size > 0
    frames = iio.imread(out)
    assert frames.ndim == 4 and len(frames) >= 2 and frames.shape[-1] == 3


def test_bad_input_exits_2():
    p = run_cli("--env-id", "NoSuchGame-v0", "--episodes", "1")
    assert p.returncode == 2
    for env_id in ENV_IDS:
        assert env_id in p.stderr
    assert "Traceback" not in p.stderr
    p = run_cli("--env-id", "SumoAnts-v0", "--agent0", "/no/such/policy.pt", "--episodes", "1")
    assert p.returncode == 2 and "no checkpoint" in p.stderr and "Traceback" not in p.stderr


def test_bad_json_path_fails_before_playing(tmp_path):
    """--json naming a folder, or a file in a missing folder, fails at once (not after hours of
    play): a million episodes would not finish within the timeout."""
    missing = str(tmp_path / "nope" / "r.json")
    for bad in (str(tmp_path), missing):
        p = subprocess.run(
            [sys.executable, "-m", "envs.evaluate", "--env-id", "SumoAnts-v0", "--episodes", "1000000", "--json", bad],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert p.returncode == 2, p.stderr
        assert bad in p.stderr and "Traceback" not in p.stderr
        assert len(p.stderr.strip().splitlines()) == 1, p.stderr  # one line, no progress: nothing played
    assert os.listdir(tmp_path) == []


def test_blow_ups_are_counted_among_the_ties(monkeypatch):
    """A round that the engine ends as unstable (a physics blow-up) is a tie, and counted as such."""
    from envs.core import Arenas
    from envs.evaluate import evaluate, format_table

    step = Arenas.step

    def blow_up_at_step_3(self, a0, a1):
        obs, reward, terminated, truncated, info = step(self, a0, a1)
        hit = self.t == 3
        info["unstable"] = info["unstable"] | hit
        info["winner"] = np.where(hit, -1, info["winner"])
        return obs, reward, terminated, truncated | hit, info

    monkeypatch.setattr(Arenas, "step", blow_up_at_step_3)
    r = evaluate("RunToGoalAnts-v0", "zero", "zero", 4, seed=0, num_arenas=2)
    assert (r["ties"], r["unstable_ties"]) == (4, 4)
    assert "4 of the ties are physics blow-ups" in format_table(r)
