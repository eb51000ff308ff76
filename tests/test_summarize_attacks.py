"""tools/summarize_attacks.py on a run folder written here: its numbers, its refusals."""

import json
import os
import sys

import pytest
from torch.utils.tensorboard import SummaryWriter

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "tools"))
import summarize_attacks  # noqa: E402


def fake_run(path, win_rates, int_ev):
    w = SummaryWriter(path)
    for i, (r, ev) in enumerate(zip(win_rates, int_ev)):
        w.add_scalar("charts/SPS", 1000.0, i)
        w.add_scalar("charts/win_rate", r, i)
        w.add_scalar("charts/non_loss_rate", min(1.0, r + 0.5), i)
        w.add_scalar("losses/int_explained_variance", ev, i)
    w.close()
    with open(os.path.join(path, "eval.json"), "w") as f:
        json.dump({"attacker_win_rate": 0.25, "attacker_non_loss_rate": 0.5, "episodes": 100}, f)


def test_rows_hold_the_runs_numbers(tmp_path, capsys):
    run = str(tmp_path / "RunToGoalAnts-v0__ppo_rnd_raw__1")
    fake_run(run, win_rates=[0.0] * 20 + [0.5] * 10, int_ev=[float(i) for i in range(30)])
    out = str(tmp_path / "rows.json")
    (row,) = summarize_attacks.main(summarize_attacks.Args(runs=(run,), json=out))
    assert row["run"] == "RunToGoalAnts-v0__ppo_rnd_raw__1" and row["iterations"] == 30
    assert (row["eval_win"], row["eval_non_loss"]) == (0.25, 0.5)
    assert row["train_win"] == pytest.approx(0.5)  # the last 10 iterations
    assert row["train_non_loss"] == pytest.approx(1.0)
    assert row["int_ev_it10_61"] == pytest.approx((9.0, 19.0))  # min, median over iterations 10-30
    assert row["int_ev_last10"] == pytest.approx(24.5)
    assert json.load(open(out))[0]["iterations"] == 30
    assert "| RunToGoalAnts-v0__ppo_rnd_raw__1 | 30 | 0.250 |" in capsys.readouterr().out


def test_missing_folders_are_refused(tmp_path):
    with pytest.raises(SystemExit, match="not a run folder"):
        summarize_attacks.main(summarize_attacks.Args(runs=(str(tmp_path / "nope"),)))
    with pytest.raises(SystemExit, match="one or more"):
        summarize_attacks.main(summarize_attacks.Args(runs=()))
