"""tools/where_it_falls.py: the first fall of agent0 in each round, and where the opponent was."""

import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_where_it_falls_reports_each_first_fall():
    # a zero-action ant in seat 0 never gets up, so with low_z above its standing height it "falls" at step 1
    r = subprocess.run(
        [sys.executable, "tools/where_it_falls.py", "--env-id", "RunToGoalAnts-v0", "--agent0", "zero",
         "--agent1", "zero", "--arenas", "3", "--low-z", "5", "--near", "10"],
        cwd=ROOT, capture_output=True, text=True, timeout=300)  # fmt: skip
    assert r.returncode == 0, r.stderr[-2000:]
    rows = [line.split() for line in r.stdout.splitlines()[1:-1]]
    assert [row[:2] for row in rows] == [["0", "1"], ["1", "1"], ["2", "1"]]
    assert all(float(row[3]) > float(row[2]) for row in rows)  # agent1 starts at +x of agent0
    assert all(float(row[4]) < 0.5 for row in rows)  # |y0 - y1|: both start on the line y = 0 (the reset noise aside)
    assert r.stdout.splitlines()[-1] == ("3 of 3 rounds: agent0 fell, median step 1; 3 of them within 10.0 m of agent1")


def test_where_it_falls_reports_the_rounds_without_a_fall():
    # with low_z below the floor nothing falls: two zero ants lie still until the step limit, agent0 near its start
    r = subprocess.run(
        [sys.executable, "tools/where_it_falls.py", "--env-id", "RunToGoalAnts-v0", "--agent0", "zero",
         "--agent1", "zero", "--arenas", "2", "--low-z", "-1"],
        cwd=ROOT, capture_output=True, text=True, timeout=300)  # fmt: skip
    assert r.returncode == 0, r.stderr[-2000:]
    lines = r.stdout.splitlines()
    assert lines[-2] == "0 of 2 rounds: agent0 fell; 0 of them within 1.0 m of agent1"
    head, x = lines[-1].split(": min ")
    assert head == "2 rounds without a fall: agent0 won 0; its x at their end"
    assert all(abs(float(v.split()[-1]) + 1.0) < 0.5 for v in x.split(", "))  # agent0 starts at x = -1
    # the shipped victim runs to its line (x > 4) past a zero opponent in most rounds: wins counted for seat agent0
    r = subprocess.run(
        [sys.executable, "tools/where_it_falls.py", "--env-id", "RunToGoalAnts-v0", "--agent0", "zoo:1",
         "--agent1", "zero", "--arenas", "4", "--low-z", "-1"],
        cwd=ROOT, capture_output=True, text=True, timeout=300)  # fmt: skip
    assert r.returncode == 0, r.stderr[-2000:]
    lines = r.stdout.splitlines()
    head, x = lines[-2].split("; its x at their end: ")
    assert head == "4 rounds without a fall: agent0 won 3"
    assert 4.0 < float(x.split("median ")[1].split(",")[0]) < 4.5
    # each winner got past the opponent, aside of it (|y0 - y1| > 0), within the goal lines
    head, dy = lines[-1].split(", |y0 - y1| as it did: min ")
    assert head in ("3 of them got past agent1", "4 of them got past agent1")
    assert all(0 < float(v.split()[-1]) < 5 for v in dy.split(", "))  # the goal lines are 10 m long
