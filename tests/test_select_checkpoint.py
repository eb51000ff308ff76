"""tools/select_checkpoint.py: candidates scored on a validation seed by their lowest rate."""

import json
import os
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
from envs.evaluate import evaluate  # noqa: E402

ZOO1 = "envs/zoo/RunToGoalAnts-v0/agent0_1.pt"


def select(*flags):
    return subprocess.run(
        [sys.executable, "tools/select_checkpoint.py", "--env-id", "RunToGoalAnts-v0", *flags],
        cwd=ROOT, capture_output=True, text=True, timeout=300)  # fmt: skip


def test_the_candidate_with_the_best_lowest_rate_is_chosen(tmp_path):
    out = tmp_path / "selection.json"
    r = select("--candidates", "zero", "random", ZOO1, "--episodes", "8", "--seed", "2", "--json", str(out))
    assert r.returncode == 0, r.stderr[-2000:]
    sel = json.loads(out.read_text())
    assert sel["chosen"] == ZOO1 and r.stdout.splitlines()[-1].startswith(f"chosen: {ZOO1} ")
    rows = {row["candidate"]: row for row in sel["candidates"]}
    assert [row["candidate"] for row in sel["candidates"]] == ["zero", "random", ZOO1]
    # the rounds are envs.evaluate's, seat 0 against each opponent on the same seed
    for other in ("random", "zero"):
        e = evaluate("RunToGoalAnts-v0", ZOO1, other, 8, seed=2)
        got = rows[ZOO1]["against"][other]
        assert (got["wins"], got["ties"], got["losses"]) == (e["wins"]["agent0"], e["ties"], e["wins"]["agent1"])
    # the score is the lowest win rate over the opponents, not the mean or the highest
    assert rows[ZOO1]["score"] == min(v["win"] for v in rows[ZOO1]["against"].values())
    assert rows["zero"]["score"] == 0.0 and rows[ZOO1]["score"] > 0.5


def test_equal_scores_go_to_the_earlier_candidate_and_non_loss_can_score():
    r = select("--candidates", "random", "zero", "--episodes", "4", "--seed", "3", "--rate", "non_loss")
    assert r.returncode == 0, r.stderr[-2000:]
    # neither ever reaches its line, and two lying ants never lose: both score 1.0 on non-losses
    assert "score 1.000" in r.stdout.splitlines()[0] and "score 1.000" in r.stdout.splitlines()[1]
    assert r.stdout.splitlines()[-1].startswith("chosen: random ")


@pytest.mark.parametrize(
    "flags, message",
    [
        (["--candidates", ZOO1, "--seed", "0"], "--seed 0 is the test seed"),
        (["--candidates", ZOO1, "envs/zoo/SumoAnts-v0/agent0_1.pt"], "candidate envs/zoo/SumoAnts-v0/agent0_1.pt"),
        (["--candidates", ZOO1, "--against", "nothere.pt"], "opponent nothere.pt: no checkpoint"),
    ],
)
def test_bad_input_is_refused_before_anything_is_played(flags, message):
    r = select(*flags)
    assert r.returncode != 0 and message in r.stderr and r.stdout == ""
