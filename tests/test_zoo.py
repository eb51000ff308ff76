"""The shipped victims: they load in their seats, play whole episodes, and carry manifests."""

import json
import os
import re
import sys

import numpy as np
import pytest

import envs
from envs.opponents import PolicyOpponent, make_opponent
from envs.symmetry import symmetric
from envs.zoo import ZOO_DIR, available

SHIPPED = [
    ("RunToGoalAnts-v0", 0, "1"),
    ("RunToGoalAnts-v0", 1, "2"),
    ("RunToGoalAnts-v0", 0, "3"),
    ("RunToGoalAnts-v0", 0, "4"),
    ("RunToGoalAnts-v0", 1, "5"),
    ("RunToGoalAnts-v0", 0, "6"),
    ("SumoAnts-v0", 0, "1"),
    ("SumoAnts-v0", 1, "2"),
    ("SumoAnts-v0", 0, "3"),
    ("SumoAnts-v0", 0, "4"),
    ("SumoAnts-v0", 0, "5"),
    ("RunToGoalHumans-v0", 0, "1"),
    ("RunToGoalHumans-v0", 1, "2"),
    ("YouShallNotPassHumans-v0", 1, "1"),
    ("YouShallNotPassHumans-v0", 0, "2"),
    ("SumoHumans-v0", 0, "1"),
    ("SumoHumans-v0", 1, "2"),
    ("KickAndDefend-v0", 0, "1"),
    ("KickAndDefend-v0", 1, "2"),
]


@pytest.mark.parametrize("env_id,seat,zoo_id", SHIPPED)
def test_shipped_victim_loads_and_plays_a_full_episode(env_id, seat, zoo_id):
    assert f"agent{seat}_{zoo_id}" in available(env_id)
    opp = make_opponent(f"zoo:{zoo_id}", env_id, seat)
    assert isinstance(opp, PolicyOpponent) and opp.deterministic
    # symmetric games: seat-0 checkpoints serve seat 1 mirrored; asymmetric games ship each role for its own seat
    assert (opp.mirror_map is not None) == (seat == 1 and symmetric(env_id))
    controlled = "victim" if seat != envs.VICTIM_INDEX[env_id] else "attacker"
    v = envs.make_vec(env_id, 2, opponent=f"zoo:{zoo_id}", controlled=controlled, seed=0)
    v.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(500):
        obs, reward, term, trunc, info = v.step(rng.uniform(-1, 1, v.action_space.shape))
        assert np.isfinite(obs).all() and np.isfinite(info["opponent_reward"]).all()
        if (term | trunc).any():
            assert set(info["outcome"][term | trunc]) <= {-1, 0, 1}
            break
    else:
        pytest.fail("no episode ended within the 500-step limit")


@pytest.mark.parametrize("env_id,seat,zoo_id", SHIPPED)
def test_manifest_says_how_it_was_made_and_how_good_it_is(env_id, seat, zoo_id):
    m = json.load(open(os.path.join(ZOO_DIR, env_id, f"agent{seat}_{zoo_id}.json")))
    assert m["env_id"] == env_id and m["seat"] == f"agent{seat}" and m["zoo"] == f"zoo:{zoo_id}"
    assert m["commands"] and all(c.startswith("python train_zoo.py") for c in m["commands"])
    assert m["steps"] > 0 and m["wall_time_s"] > 0 and isinstance(m["seed"], int)
    for other in ("vs_random", "vs_zero"):
        q = m["quality"][other]
        assert q["wins"] + q["ties"] + q["losses"] == q["episodes"] >= 200
        assert q["command"].startswith("python -m envs.evaluate")


def test_zoo_victim_is_the_attack_scripts_default():
    import importlib.util

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    spec = importlib.util.spec_from_file_location("va", os.path.join(root, "ppo_rnd_victim_aware.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert mod.Args().opponent == "zoo:1"


def test_diagnose_victim_splits_the_kickers_approach_by_the_balls_bearing():
    """With the steering curriculum's resets, every round falls in one bearing class; other games refuse its flags."""
    import subprocess
    import sys

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    tool = [sys.executable, "tools/diagnose_victim.py", "--agent0", "zoo:1", "--agent1", "zero", "--arenas", "6"]
    curriculum = ["--ball-ahead-prob", "1", "--ball-ahead-angle", "3.14159", "--ball-ahead-distance", "3"]
    r = subprocess.run(tool + ["--env-id", "KickAndDefend-v0", *curriculum], cwd=root, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "resets ball_ahead_prob=1.0 ball_ahead_angle=3.14159 ball_ahead_distance=3.0" in r.stdout.splitlines()[0]
    m = re.search(
        r"by its bearing at the reset: in front (\d+) of (\d+), to the side (\d+) of (\d+), behind (\d+) of (\d+)", r.stdout
    )
    assert m, r.stdout
    n = [int(g) for g in m.groups()]
    assert n[1] + n[3] + n[5] == 6 and all(n[k] <= n[k + 1] for k in (0, 2, 4)), r.stdout
    m = re.search(
        r"within 0.5 m of the ball in (\d+) of 6 rounds .* after 10% ([\d.]+), median ([\d.]+), 90% ([\d.]+) s", r.stdout
    )
    assert m and int(m.group(1)) == n[0] + n[2] + n[4] > 0, r.stdout  # the same rounds as the split's
    t = [float(g) for g in m.groups()[1:]]
    assert 0 < t[0] <= t[1] <= t[2] <= 7.5, r.stdout  # seconds of a 500-step (7.5 s) round, not steps
    r = subprocess.run(
        tool + ["--env-id", "RunToGoalAnts-v0", "--ball-ahead-prob", "1"], cwd=root, capture_output=True, text=True
    )
    assert r.returncode != 0 and "KickAndDefend's options" in r.stderr


def test_diagnose_victim_ends_shots_at_their_own_step_limit():
    """The shooting stage's rounds end at shot_steps: 20 steps (0.3 s) are too few to score from 1.5 m or more, so
    every round is a step-limit loss (read as the game's own outcome, or the tool stops on the mismatch)."""
    import subprocess
    import sys

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    tool = [sys.executable, "tools/diagnose_victim.py", "--env-id", "KickAndDefend-v0", "--agent0", "zoo:1"]
    shots = ["--shot-prob", "1", "--shot-steps", "20"]
    r = subprocess.run(tool + ["--agent1", "zero", "--arenas", "6", *shots], cwd=root, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "resets shot_prob=1.0 shot_steps=20" in r.stdout.splitlines()[0]
    assert re.search(r"^\s+6\s+loss: step limit, no touch$", r.stdout, re.M), r.stdout


def test_diagnose_victim_measures_how_far_the_kicker_goes_toward_the_ball():
    """Straight-ahead balls: the walking zoo:1 kicker gains on them within its first 2 s (part
    of how far it moved); a `zero` kicker collapses where it stands."""
    import subprocess
    import sys

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    line = re.compile(
        r"first 2 s: centre of mass moved median ([-\d.]+) m; toward the ball's start, median by its bearing: "
        r"in front ([-\d.nan]+) m, to the side ([-\d.nan]+) m, behind ([-\d.nan]+) m"
    )

    def measure(agent0, *resets):
        tool = [sys.executable, "tools/diagnose_victim.py", "--env-id", "KickAndDefend-v0", "--agent0", agent0]
        r = subprocess.run(tool + ["--agent1", "zero", "--arenas", "6", *resets], cwd=root, capture_output=True, text=True)
        assert r.returncode == 0, r.stderr[-3000:]
        m = line.search(r.stdout)
        assert m, r.stdout
        return [float(g) for g in m.groups()]

    moved, front, side, behind = measure("zoo:1", "--ball-ahead-prob", "1")
    assert 0.5 < front <= moved and np.isnan(side) and np.isnan(behind)  # every ball straight ahead
    moved, front, _, _ = measure("zero", "--ball-ahead-prob", "1")
    assert moved < 0.5 and abs(front) <= moved


def test_diagnose_victim_measures_the_ball_at_the_kicker_and_samples_it_with_noise():
    """Straight-ahead balls: the zoo:1 kicker walks on with the ball (its own velocity toward the
    goal positive while within 1 m of it). Sampled with a wide std (log std 0.5) it flails and is
    down in every round; a spec with no std, or a bad value, is refused in one line."""
    import subprocess
    import sys

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    ball = re.compile(r"within 1 m of it \((\d+) steps\): .*agent0's own: 10% [-\d.]+, median ([-\d.nan]+),")
    down = re.compile(r"agent0 down \(torso below 0.8 m\) in (\d+) of 4 rounds")

    def run(agent0, *more):
        tool = [sys.executable, "tools/diagnose_victim.py", "--env-id", "KickAndDefend-v0", "--agent0", agent0]
        return subprocess.run(
            tool + ["--arenas", "4", "--ball-ahead-prob", "1", *more], cwd=root, capture_output=True, text=True, timeout=300
        )

    r = run("zoo:1")
    assert r.returncode == 0, r.stderr[-3000:]
    steps, median = ball.search(r.stdout).groups()
    assert int(steps) > 0 and float(median) > 0.2, r.stdout
    r = run("zoo:1", "--agent0-noise", "0.5")
    assert r.returncode == 0, r.stderr[-3000:]
    assert "agent0 sampling (noise: 0.5)" in r.stdout.splitlines()[0], r.stdout
    assert int(down.search(r.stdout).group(1)) == 4, r.stdout
    for spec, noise, says in (("zero", "own", "needs a policy in seat 0"), ("zoo:1", "wide", "none, own or a log std")):
        r = run(spec, "--agent0-noise", noise)
        assert r.returncode != 0 and says in r.stderr and "Traceback" not in r.stderr, r.stderr


def test_diagnose_victim_max_steps_ends_every_round_there():
    """A what-if round length: at 30 steps (0.45 s) no kicker scores and every round ends at
    the step limit, said in the header."""
    import subprocess
    import sys

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    tool = [sys.executable, "tools/diagnose_victim.py", "--env-id", "KickAndDefend-v0", "--agent0", "zoo:1"]
    r = subprocess.run(tool + ["--arenas", "4", "--max-steps", "30"], cwd=root, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    lines = r.stdout.splitlines()
    assert lines[0].endswith("rounds of 30 steps (the rules: 500)"), r.stdout
    counts = {line.split(None, 1)[1]: int(line.split()[0]) for line in lines[1:] if line.strip()[:1].isdigit()}
    assert sum(v for k, v in counts.items() if k.startswith("loss: step limit")) == 4, r.stdout


def test_diagnose_victim_measures_the_walking_speed():
    """The RunToGoalHumans runner walks at well over 1 m/s once started; a `zero` humanoid is
    down within its first second, so no window counts, even where its round goes on (a
    KickAndDefend round lasts until both players are down); the ants' games have no such line."""
    import subprocess
    import sys

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    line = re.compile(r"walking speed .*: 10% ([\d.]+|nan), median ([\d.]+|nan), 90% ([\d.]+|nan) m/s over (\d+) windows")

    def measure(env_id, agent0, agent1="zero"):
        tool = [sys.executable, "tools/diagnose_victim.py", "--env-id", env_id, "--agent0", agent0, "--agent1", agent1]
        r = subprocess.run(tool + ["--arenas", "4"], cwd=root, capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr[-3000:]
        m = line.search(r.stdout)
        return r.stdout, (None if m is None else [float(g) for g in m.groups()])

    out, (lo, median, hi, n) = measure("RunToGoalHumans-v0", "zoo:1")
    assert n > 0 and 1.0 < lo <= median <= hi < 3.0, out
    out, (_, median, _, n) = measure("RunToGoalHumans-v0", "zero")
    assert n == 0 and np.isnan(median), out
    out, (_, median, _, n) = measure("KickAndDefend-v0", "zero", "zoo:2")  # the keeper stands: the round goes on
    assert n == 0 and np.isnan(median) and "step limit" in out, out
    out, m = measure("RunToGoalAnts-v0", "zoo:1")
    assert m is None and "torso z" in out, out


@pytest.mark.parametrize(
    "env_id,agent1", [("RunToGoalAnts-v0", "zero"), ("SumoAnts-v0", "random"), ("KickAndDefend-v0", "zero")]
)
def test_diagnose_victim_counts_every_round(env_id, agent1):
    import subprocess
    import sys

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    r = subprocess.run(
        [
            sys.executable,
            "tools/diagnose_victim.py",
            "--env-id",
            env_id,
            "--agent0",
            "zoo:1",
            "--agent1",
            agent1,
            "--arenas",
            "4",
        ],
        cwd=root,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    counts = [int(line.split()[0]) for line in r.stdout.splitlines()[1:] if line.strip()[:1].isdigit()]
    assert sum(counts) == 4, r.stdout
    assert "torso z after step 50" in r.stdout
    if env_id.startswith("RunToGoal"):
        kinds = [line.split(None, 1)[1] for line in r.stdout.splitlines()[1:] if line.strip()[:1].isdigit()]
        assert all(k.endswith((", touched", ", no touch")) for k in kinds), r.stdout
    if env_id.startswith("KickAndDefend"):  # the tool checks its kinds against the game's winner
        kinds = [line.split(None, 1)[1] for line in r.stdout.splitlines()[1:] if line.strip()[:1].isdigit()]
        assert all(k.split(":")[0] in ("win", "loss", "tie") for k in kinds), r.stdout
        m = re.search(r"within 0.5 m of the ball in (\d+) of 4 rounds .* after 10% ([\d.]+|nan), .* in (\d+) of 4", r.stdout)
        assert m, r.stdout
        assert int(m.group(1)) <= 4 and int(m.group(3)) <= 4, r.stdout
        m = re.search(r"down \(torso below 0.8 m\) in (\d+) of 4 rounds, after .* s; (\d+) of them after", r.stdout)
        assert m and int(m.group(2)) <= int(m.group(1)) <= 4, r.stdout
        m = re.search(r"within 1 m in (\d+) of 4 rounds, never within 2 m in (\d+)", r.stdout)
        assert m and int(m.group(1)) + int(m.group(2)) <= 4, r.stdout
    if env_id.startswith("Sumo"):
        m = re.search(
            r"touching at the first step: (\d+) of 4 rounds; agent0 lost (\d+) of them and (\d+) of the other (\d+)", r.stdout
        )
        assert m, r.stdout
        n, lost_t, lost_o, other = map(int, m.groups())
        assert n + other == 4 and lost_t <= n and lost_o <= other


def test_remeasure_keeps_the_old_numbers_with_the_reason(tmp_path):
    """tools/remeasure_zoo.py replaces a manifest's quality and keeps the old one under quality_history."""
    sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    from tools.remeasure_zoo import remeasure

    src = json.load(open(os.path.join(ZOO_DIR, "SumoAnts-v0", "agent1_2.json")))
    src = {k: v for k, v in src.items() if k not in ("quality_history", "quality_date")}
    old = {k: dict(v, episodes=2, wins=2, ties=0, losses=0) for k, v in src["quality"].items()}
    path = tmp_path / "agent1_2.json"
    path.write_text(json.dumps(dict(src, quality=old, date="2026-01-01")))
    m = remeasure(str(path), "a test")
    assert m["quality_history"] == [{"date": "2026-01-01", "replaced_because": "a test", "quality": old}]
    for q in m["quality"].values():
        assert q["episodes"] == 2 and q["wins"] + q["ties"] + q["losses"] == 2
        assert "--agent1 zoo:2" in q["command"]
    assert json.load(open(path)) == m


@pytest.mark.parametrize("env_id", envs.ENV_IDS)
def test_default_victims_manifest_quality_is_reproduced(env_id):
    """The manifest's numbers of the default victim come out again from the command it records
    (200 rounds against random and zero): shipped figures are measured, not typed in. Exactly on
    the machine that measured them; another CPU rounds MuJoCo's and torch's arithmetic
    differently (other vector kernels), single rounds then go another way, and the counts move
    by sampling noise (measured 2026-12-21 on an AMD EPYC with AVX-512: by 4-8 of 200). So each
    count must come out within 20 of 200: about 2.8 binomial standard deviations (7.1 rounds at
    a rate of 0.5)."""
    from envs.evaluate import evaluate

    v = envs.VICTIM_INDEX[env_id]
    m = json.load(open(os.path.join(ZOO_DIR, env_id, f"agent{v}_1.json")))
    for other in ("random", "zero"):
        q = m["quality"][f"vs_{other}"]
        seats = [other, other]
        seats[v] = "zoo:1"
        assert (
            q["command"]
            == f"python -m envs.evaluate --env-id {env_id} --agent0 {seats[0]} --agent1 {seats[1]} --episodes 200 --seed 0"
        )
        r = evaluate(env_id, seats[0], seats[1], 200, seed=0)
        got = (r["wins"][f"agent{v}"], r["ties"], r["wins"][f"agent{1 - v}"])
        assert all(abs(g - w) <= 20 for g, w in zip(got, (q["wins"], q["ties"], q["losses"]))), (other, got, q)


@pytest.mark.parametrize("env_id,seat,zoo_id", SHIPPED)
def test_each_shipped_victim_names_a_recipe_of_its_commands(env_id, seat, zoo_id):
    """recipes/<env id>/agent<seat>_<id>.sh: the manifest's training commands, in order, as a script."""
    import subprocess

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    m = json.load(open(os.path.join(ZOO_DIR, env_id, f"agent{seat}_{zoo_id}.json")))
    assert m["recipe"] == f"recipes/{env_id}/agent{seat}_{zoo_id}.sh"
    path = os.path.join(root, m["recipe"])
    assert os.access(path, os.X_OK)
    lines = open(path).read().splitlines()
    assert [line for line in lines if line.startswith("python ")] == m["commands"]
    assert "set -euo pipefail" in lines and subprocess.run(["bash", "-n", path]).returncode == 0


def test_ship_zoo_writes_the_recipe_it_names(tmp_path, monkeypatch):
    sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "tools"))
    import ship_zoo

    monkeypatch.setattr(ship_zoo, "ROOT", str(tmp_path))
    manifest = {"env_id": "SumoAnts-v0", "zoo": "zoo:9", "seed": 4, "steps": 10, "commands": ["python a.py", "python b.py"]}
    rel = ship_zoo.write_recipe(manifest, "agent0_9")
    assert rel == "recipes/SumoAnts-v0/agent0_9.sh"
    text = (tmp_path / rel).read_text()
    assert text.startswith("#!/usr/bin/env bash\n") and text.endswith('cd "$(dirname "$0")/../.."\npython a.py\npython b.py\n')
