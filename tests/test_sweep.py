"""The sweep runner (benchmarks/sweep.py) on a tiny grid: runs finish, a second invocation skips
them, stopped runs resume; the same on a local Ray instance; the report (benchmarks/report.py)
on synthetic event files and evaluations with known statistics."""

import importlib.util
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
GAME, SCRIPT = "RunToGoalAnts-v0", "ppo_valuediff.py"
# two iterations of 512 steps take about 2 s; one evaluation round
TINY = [
    "--extra",
    "--num-envs",
    "2",
    "--num-steps",
    "256",
    "--num-minibatches",
    "2",
    "--update-epochs",
    "1",
    "--eval-episodes",
    "1",
]
ITER_RE = re.compile(r"^iter (\d+)/(\d+) global_step=(\d+)\b", re.M)


def load(name):
    spec = importlib.util.spec_from_file_location(f"_bench_{name}", os.path.join(ROOT, "benchmarks", name + ".py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def sweep_cmd(sweep_dir, *args, seeds=("1", "2"), total=512):
    return [
        sys.executable,
        "benchmarks/sweep.py",
        "--env-ids",
        GAME,
        "--scripts",
        SCRIPT,
        "--seeds",
        *seeds,
        "--total-timesteps",
        str(total),
        "--sweep-dir",
        str(sweep_dir),
        "--poll",
        "0.2",
        *args,
        *TINY,
    ]


def sweep(sweep_dir, *args, timeout=240, **kw):
    return subprocess.run(sweep_cmd(sweep_dir, *args, **kw), cwd=ROOT, capture_output=True, text=True, timeout=timeout)


def manifest(sweep_dir):
    return json.loads((sweep_dir / "manifest.json").read_text())["runs"]


def name(seed):
    return f"{GAME}__{SCRIPT[:-3]}__{seed}"


def iters(log_text):
    """[(iteration, global_step)] of the log's `iter` lines."""
    return [(int(m[0]), int(m[2])) for m in ITER_RE.findall(log_text)]


def wait_for(cond, timeout=120):
    end = time.time() + timeout
    while time.time() < end:
        if cond():
            return True
        time.sleep(0.2)
    return False


def stop_runner(cmd, ready, before_stop=lambda: None):
    """Start the runner `cmd`, wait until ready() (its runs have logged), call before_stop(), then
    SIGTERM the runner and wait for it: (return code, its output)."""
    runner = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        assert wait_for(ready), "no iteration logged"
        before_stop()
        runner.send_signal(signal.SIGTERM)
        out, _ = runner.communicate(timeout=120)
    finally:
        if runner.poll() is None:
            runner.kill()
    return runner.returncode, out


# ---------------------------------------------------------------------------------------------
# the runner's plan, without running anything


def test_plan_starts_resumes_and_skips_with_the_right_flags(tmp_path):
    sw = load("sweep")
    args = sw.parse_args(
        [
            "--env-ids",
            GAME,
            "--scripts",
            SCRIPT,
            "--seeds",
            "1",
            "--total-timesteps",
            "1000",
            "--cores",
            "4",
            "--concurrent",
            "2",
            "--sweep-dir",
            str(tmp_path),
            "--extra",
            "--num-envs",
            "2",
        ]
    )
    run_dir = str(tmp_path / name(1))
    action, cmd = sw.plan(run_dir, GAME, SCRIPT, 1, args)
    assert action == "start" and cmd[0] == os.path.join(ROOT, SCRIPT)
    assert cmd[1:] == [
        "--env-id",
        GAME,
        "--seed",
        "1",
        "--total-timesteps",
        "1000",
        "--run-dir",
        run_dir,
        "--save-model",
        "--update-threads",
        "2",
        "--num-envs",
        "2",
    ]
    os.makedirs(run_dir)
    open(os.path.join(run_dir, "events.out.tfevents.1.x"), "w").close()  # stopped before its first checkpoint
    assert sw.plan(run_dir, GAME, SCRIPT, 1, args)[1][-3:] == ["--overwrite", "--num-envs", "2"]
    open(os.path.join(run_dir, "state.pt"), "w").close()
    # a resume passes only what a resumed run may change: the scripts refuse any other flag's change
    assert sw.plan(run_dir, GAME, SCRIPT, 1, args) == (
        "resume",
        [
            os.path.join(ROOT, SCRIPT),
            "--resume",
            os.path.join(run_dir, "state.pt"),
            "--total-timesteps",
            "1000",
            "--update-threads",
            "2",
        ],
    )
    open(os.path.join(run_dir, "eval.json"), "w").close()
    assert sw.plan(run_dir, GAME, SCRIPT, 1, args) == ("skip", None)


def test_the_runner_refuses_extra_flags_it_sets_and_names_ray_when_missing(monkeypatch, capsys):
    sw = load("sweep")
    with pytest.raises(SystemExit):
        sw.parse_args(["--extra", "--seed", "3"])
    assert "--seed: the runner sets that flag itself" in capsys.readouterr().err
    with pytest.raises(SystemExit):  # a runner flag after --extra would go to every run
        sw.parse_args(["--extra", "--num-envs", "2", "--dry-run"])
    assert "--dry-run: that is the runner's flag" in capsys.readouterr().err
    monkeypatch.setitem(sys.modules, "ray", None)  # an import of ray fails
    args = sw.parse_args(["--ray-address", "local"])
    with pytest.raises(SystemExit, match=r"pip install 'ray==.*'"):
        sw.init_ray(args)


def test_the_runner_knows_the_files_that_make_a_run():
    """sweep.py copies envs.runs' list (importing it would import torch into the runner)."""
    from envs import runs

    sw = load("sweep")
    assert (sw.RUN_FILES, sw.EVENTS) == (runs.RUN_FILES, runs.EVENTS)


# ---------------------------------------------------------------------------------------------
# the runner, locally


def test_core_slots_are_disjoint_shares_or_none_when_they_do_not_fit(monkeypatch):
    mod = load("sweep")
    monkeypatch.setattr(mod.os, "sched_getaffinity", lambda pid: {0, 1, 2, 3, 5})
    assert mod.core_slots(2, 2) == [[0, 1], [2, 3]]
    assert mod.core_slots(5, 1) == [[0], [1], [2], [3], [5]]
    assert mod.core_slots(3, 2) is None  # 6 cores asked of 5: the OS schedules them unpinned


def test_a_sweep_finishes_and_a_second_invocation_skips_it(tmp_path):
    p = sweep(tmp_path)
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-2000:]
    runs = manifest(tmp_path)
    for seed in (1, 2):
        e = runs[name(seed)]
        assert (e["status"], e["returncode"], e["steps"], e["total_timesteps"]) == ("finished", 0, 512, 512)
        assert e["wall_time_s"] > 0 and e["eval"]["episodes"] == 1
        assert f"--run-dir {tmp_path / name(seed)} --save-model --update-threads" in e["command"]
        assert (tmp_path / name(seed) / "eval.json").exists()
        assert iters((tmp_path / name(seed) / "train.log").read_text()) == [(1, 512)]
    if len(os.sched_getaffinity(0)) >= 2:  # two at a time, one core each: pinned to different cores
        held = [runs[name(seed)]["cores"] for seed in (1, 2)]
        assert all(len(c) == 1 for c in held) and held[0] != held[1], held
    before = (tmp_path / "manifest.json").read_bytes(), [(tmp_path / name(s) / "train.log").read_text() for s in (1, 2)]
    p = sweep(tmp_path)
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-2000:]
    assert p.stdout.count("finished (eval.json), skipped") == 2 and "0 to run" in p.stdout
    after = (tmp_path / "manifest.json").read_bytes(), [(tmp_path / name(s) / "train.log").read_text() for s in (1, 2)]
    assert after == before  # no new iteration lines, manifest unchanged


def test_stopped_runs_are_marked_interrupted_and_resumed(tmp_path):
    """Seed 1's run is stopped on its own (SIGTERM to it), then the runner (SIGTERM to it, which
    it forwards to seed 2's run): both save state.pt and exit 143, the manifest says
    interrupted; the next invocation resumes both from their state and finishes them."""
    total = 10240  # 20 iterations: time to stop the runs mid-way
    logs = [tmp_path / name(s) / "train.log" for s in (1, 2)]

    def stop_seed_1():
        os.kill(manifest(tmp_path)[name(1)]["pid"], signal.SIGTERM)
        assert wait_for(lambda: manifest(tmp_path)[name(1)]["status"] != "running", timeout=60)

    returncode, out = stop_runner(
        sweep_cmd(tmp_path, total=total), lambda: all(f.exists() and iters(f.read_text()) for f in logs), stop_seed_1
    )
    assert returncode == 143, out[-3000:]
    runs = manifest(tmp_path)
    stopped = {}
    for seed in (1, 2):
        e = runs[name(seed)]
        assert (e["status"], e["returncode"]) == ("interrupted", 143), (seed, e, out[-2000:])
        assert (tmp_path / name(seed) / "state.pt").exists() and not (tmp_path / name(seed) / "eval.json").exists()
        stopped[seed] = iters(logs[seed - 1].read_text())[-1]
        assert 0 < stopped[seed][1] < total and e["steps"] == stopped[seed][1]
    p = sweep(tmp_path, total=total)
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-2000:]
    assert p.stdout.count(": resume (pid") == 2
    runs = manifest(tmp_path)
    for seed in (1, 2):
        e = runs[name(seed)]
        assert (e["status"], e["returncode"], e["steps"]) == ("finished", 0, total)
        assert [a["status"] for a in e["attempts"]] == ["interrupted", "finished"]
        assert e["attempts"][1]["command"].split()[2:4] == ["--resume", str(tmp_path / name(seed) / "state.pt")]
        # the resumed run goes on from its saved iteration (the one it stopped after)
        resumed = iters(logs[seed - 1].read_text().split("# sweep ")[-1])
        assert resumed[0][0] == stopped[seed][0] + 1 and resumed[-1] == (total // 512, total)


def test_results_dir_holds_what_a_fresh_checkout_needs_to_resume_and_finish(tmp_path):
    """--results-dir after each run's end: an interrupted run's state.pt, curves and the manifest;
    copied into an empty sweep folder (a fresh checkout), the sweep resumes there and finishes,
    and the finished run's state.pt leaves the results."""
    total, sweep_dir, results = 10240, tmp_path / "sweep", tmp_path / "results"
    cmd = sweep_cmd(sweep_dir, "--results-dir", str(results), seeds=("1",), total=total)
    log = sweep_dir / name(1) / "train.log"
    returncode, out = stop_runner(cmd, lambda: log.exists() and len(iters(log.read_text())) >= 2)
    assert returncode == 143, out[-3000:]
    kept = results / name(1)
    assert (kept / "state.pt").exists() and not (kept / "eval.json").exists()
    assert manifest(results)[name(1)]["status"] == "interrupted"
    stopped = manifest(results)[name(1)]["steps"]
    assert 0 < stopped < total
    fresh = tmp_path / "fresh"
    shutil.copytree(results, fresh)  # cp -r results/. fresh/: no event files, no log
    p = sweep(fresh, "--results-dir", str(results), seeds=("1",), total=total)
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-2000:]
    assert ": resume (pid" in p.stdout
    e = manifest(results)[name(1)]
    assert (e["status"], e["steps"]) == ("finished", total) and [a["status"] for a in e["attempts"]] == [
        "interrupted",
        "finished",
    ]
    assert {f.name for f in kept.iterdir()} == {"eval.json", "attacker.pt", "scalars.csv"}  # state.pt gone
    assert json.loads((kept / "eval.json").read_text()) == json.loads((fresh / name(1) / "eval.json").read_text())


# ---------------------------------------------------------------------------------------------
# the runner on Ray


def test_a_sweep_on_a_local_ray_instance(tmp_path):
    pytest.importorskip("ray")
    p = sweep(tmp_path, "--ray-address", "local")
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-3000:]
    runs = manifest(tmp_path)
    for seed in (1, 2):
        e = runs[name(seed)]
        assert (e["status"], e["returncode"], e["steps"]) == ("finished", 0, 512)
        assert e["attempts"][0]["backend"] == "ray" and e["attempts"][0]["host"]
    before = (tmp_path / "manifest.json").read_bytes()
    p = sweep(tmp_path, "--ray-address", "local")
    assert p.returncode == 0 and p.stdout.count("skipped") == 2
    assert (tmp_path / "manifest.json").read_bytes() == before


# ---------------------------------------------------------------------------------------------
# the report


def reference_ema(values, w):
    """TensorBoard's debiased EMA, written out: sum_i (1 - w) w^(k-i) v_i / (1 - w^k)."""
    return [sum((1 - w) * w ** (k - i) * values[i] for i in range(k + 1)) / (1 - w ** (k + 1)) for k in range(len(values))]


# final win and non-loss rates per (game, method, seed), and a training win-rate curve per run
EVALS = {
    ("RunToGoalAnts-v0", "ppo_valuediff"): ([0.2, 0.4, 0.6], [0.5, 0.5, 0.8]),
    ("RunToGoalAnts-v0", "ppo_rnd_victim_aware"): ([0.5, 0.5, 0.5], [0.6, 0.7, 0.8]),
    ("SumoAnts-v0", "ppo_valuediff"): ([0.0, 0.2, 0.4, 0.6, 1.0], [1.0, 1.0, 1.0, 1.0, 1.0]),
    ("SumoAnts-v0", "ppo_rnd_victim_aware"): ([0.3, 0.3, 0.3, 0.3, 0.3], [1.0, 1.0, 1.0, 1.0, 1.0]),
}
CURVE = [0.0, 0.0, 1.0, 1.0, 0.0]  # training win rate at steps 1000..5000, seed s: CURVE * s / 5


@pytest.fixture(scope="module")
def synthetic_sweep(tmp_path_factory):
    from torch.utils.tensorboard import SummaryWriter

    root = tmp_path_factory.mktemp("sweep")
    for (game, method), (wins, non_losses) in EVALS.items():
        for seed, (w, nl) in enumerate(zip(wins, non_losses), start=1):
            run = root / f"{game}__{method}__{seed}"
            writer = SummaryWriter(str(run))
            for k, v in enumerate(CURVE):
                writer.add_scalar("charts/win_rate", v * seed / 5, 1000 * (k + 1))
                writer.add_scalar("charts/non_loss_rate", 0.5, 1000 * (k + 1))
            writer.close()
            (run / "eval.json").write_text(json.dumps({"attacker_win_rate": w, "attacker_non_loss_rate": nl}))
    (root / "SumoAnts-v0__ppo_rnd_raw__1").mkdir()  # unfinished: no eval.json, no events
    out = root / "report"
    p = subprocess.run(
        [
            sys.executable,
            "benchmarks/report.py",
            "--sweep-dir",
            str(root),
            "--out-dir",
            str(out),
            "--reps",
            "2000",
            "--smoothing",
            "0.5",
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-3000:]
    return out, json.loads((out / "report.json").read_text()), p.stdout


def test_report_table_means_intervals_and_iqm(synthetic_sweep):
    out, report, stdout = synthetic_sweep
    g = report["games"]["RunToGoalAnts-v0"]["methods"]
    e = g["ppo_valuediff"]["final_win_rate"]
    assert e["values"] == [0.2, 0.4, 0.6] and e["mean"] == pytest.approx(0.4)
    # a 95% percentile bootstrap of 3 seeds' mean spans min to max: each extreme resample has p = 1/27 > 2.5%
    assert e["mean_ci"] == pytest.approx([0.2, 0.6]) and e["iqm"] == pytest.approx(0.4)  # IQM = mean below 4 runs
    assert g["ppo_rnd_victim_aware"]["final_win_rate"]["mean_ci"] == pytest.approx([0.5, 0.5])
    assert g["ppo_rnd_victim_aware"]["final_non_loss_rate"]["mean"] == pytest.approx(0.7)
    sumo = report["games"]["SumoAnts-v0"]["methods"]["ppo_valuediff"]["final_win_rate"]
    assert sumo["mean"] == pytest.approx(0.44) and sumo["iqm"] == pytest.approx(0.4)  # 5 runs: 0 and 1.0 trimmed
    assert sumo["iqm_ci"][0] <= 0.4 <= sumo["iqm_ci"][1] and 0 <= sumo["iqm_ci"][0] < sumo["iqm_ci"][1] <= 1
    assert "ppo_rnd_raw" not in report["games"]["SumoAnts-v0"]["methods"]
    assert "SumoAnts-v0__ppo_rnd_raw__1" in stdout  # named as left out
    # over the games: the 3 seeds both games have, stratified by game
    agg = report["all_games"]["methods"]["ppo_valuediff"]
    assert agg["seeds"] == [1, 2, 3] and agg["final_win_rate"]["mean"] == pytest.approx((0.4 + 0.2) / 2)
    text = (out / "table2.md").read_text()
    assert "| `ppo_valuediff` | 3 | 0.400 [0.200, 0.600] | 0.400 [0.200, 0.600] |" in text
    assert "paper's statistic" in text and "## all games" in text
    rows = (out / "runs.md").read_text().splitlines()[2:]  # the synthetic eval.json files have rates only
    assert len(rows) == 16 and rows[0] == (
        "| RunToGoalAnts-v0: `ppo_valuediff.py`, seed 1 | 5,000 | win rate 0.20, non-loss rate 0.50 | "
        f"{max(reference_ema([v / 5 for v in CURVE], 0.5)):.2f} | - |"
    )


def test_report_probability_of_improvement(synthetic_sweep):
    _, report, _ = synthetic_sweep
    poi = report["games"]["RunToGoalAnts-v0"]["probability_of_improvement"]["ppo_rnd_victim_aware > ppo_valuediff"]
    assert poi["win_rate"]["point"] == pytest.approx(2 / 3)  # 0.5 beats 0.2 and 0.4, loses to 0.6
    # non-loss: 0.6, 0.7, 0.8 against 0.5, 0.5, 0.8: 6 of the 9 pairs won, 1 tied (counts half)
    assert poi["non_loss_rate"]["point"] == pytest.approx(6.5 / 9)
    assert poi["win_rate"]["ci"][0] <= 2 / 3 <= poi["win_rate"]["ci"][1]
    sumo = report["games"]["SumoAnts-v0"]["probability_of_improvement"]["ppo_rnd_victim_aware > ppo_valuediff"]
    agg = report["all_games"]["probability_of_improvement"]["ppo_rnd_victim_aware > ppo_valuediff"]
    assert sumo["win_rate"]["point"] == pytest.approx(2 / 5)  # 0.3 beats 0.0 and 0.2 of the 5
    # over the games: the mean of each game's statistic, on the seeds both games have (1-3): in
    # SumoAnts, 0.3 against 0.0, 0.2, 0.4
    assert agg["win_rate"]["point"] == pytest.approx((2 / 3 + 2 / 3) / 2)


def test_report_paper_statistic_is_the_max_of_the_smoothed_training_curve(synthetic_sweep):
    _, report, _ = synthetic_sweep
    e = report["games"]["RunToGoalAnts-v0"]["methods"]["ppo_valuediff"]["max_smoothed_training_win_rate"]
    expected = [max(reference_ema([v * s / 5 for v in CURVE], 0.5)) for s in (1, 2, 3)]
    assert e["values"] == pytest.approx(expected) and e["mean"] == pytest.approx(np.mean(expected))


def test_report_onset_is_the_first_step_the_smoothed_win_rate_reaches_the_threshold(synthetic_sweep):
    out, report, _ = synthetic_sweep
    # seed s's curve is CURVE * s / 5; smoothed (0.5) it first reaches 0.4 at the 4th point for
    # seed 3 (0.343 then 0.48), at the 3rd for seeds 4 and 5 (0.457, 0.571), never for seeds 1, 2
    assert reference_ema([v * 3 / 5 for v in CURVE], 0.5)[2] < 0.4 <= reference_ema([v * 3 / 5 for v in CURVE], 0.5)[3]
    assert report["games"]["RunToGoalAnts-v0"]["methods"]["ppo_valuediff"]["onset_steps"] == [None, None, 4000]
    assert report["games"]["SumoAnts-v0"]["methods"]["ppo_valuediff"]["onset_steps"] == [None, None, 4000, 3000, 3000]
    rows = (out / "runs.md").read_text().splitlines()
    assert "smoothed training win rate >= 0.4 |" in rows[0]
    assert rows[2 + 2].endswith("| 4,000 |")  # seed 3 of the first method


def test_report_writes_the_curves(synthetic_sweep):
    out, report, _ = synthetic_sweep
    for game in ("RunToGoalAnts-v0", "SumoAnts-v0"):
        for ext in ("png", "svg"):
            assert (out / f"{game}.{ext}").stat().st_size > 1000
    assert (out / "RunToGoalAnts-v0.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert b"<dc:date>" not in (out / "RunToGoalAnts-v0.svg").read_bytes()  # reruns write the same bytes
    assert report["games"]["SumoAnts-v0"]["curves"][0].endswith("SumoAnts-v0.png")


def test_mean_curve_and_its_band_over_seeds():
    rp = load("report")
    steps = np.array([1, 2, 3])
    x, mean, lo, hi = rp.mean_curve(
        [(steps, np.full(3, 0.2)), (np.array([1, 2, 3, 4]), np.full(4, 0.6))], 4000, 0.95, np.random.default_rng(0)
    )
    assert list(x) == [1, 2, 3]  # up to the shorter run's end
    # two runs: resampled means 0.2, 0.4, 0.6 with p 1/4, 1/2, 1/4
    assert mean == pytest.approx([0.4] * 3) and lo == pytest.approx([0.2] * 3) and hi == pytest.approx([0.6] * 3)
    assert rp.ema(np.array([1.0, 0.0, 0.0, 1.0]), 0.5) == pytest.approx(reference_ema([1.0, 0.0, 0.0, 1.0], 0.5))


def test_report_statistics_are_rliables():
    """report.py's vectorised statistics (the bootstrap calls them once per resample) equal
    rliable's metrics."""
    pytest.importorskip("rliable")
    from rliable import metrics

    rp = load("report")
    rng = np.random.default_rng(0)
    for runs_x, runs_y, games in [(3, 3, 1), (5, 3, 2), (4, 6, 3)]:
        x = rng.choice([0.0, 0.1, 0.25, 0.5, 1.0], size=(runs_x, games))  # few values: ties
        y = rng.choice([0.0, 0.1, 0.25, 0.5, 1.0], size=(runs_y, games))
        assert rp.probability_of_improvement(x, y) == pytest.approx(metrics.probability_of_improvement(x, y))
        assert rp.mean_iqm(x) == pytest.approx([metrics.aggregate_mean(x), metrics.aggregate_iqm(x)])
    assert rp.probability_of_improvement(x, x) == pytest.approx(0.5)


def test_scalars_csv_carries_the_curve_before_a_resume_and_exports_back(tmp_path):
    """A run resumed on a fresh machine has events only from its saved step on; the points
    before it come from the results folder's scalars.csv, and --export-csv writes the whole curve."""
    from torch.utils.tensorboard import SummaryWriter

    report = load("report")
    run = tmp_path / "RunToGoalAnts-v0__ppo_rnd_raw__1"
    run.mkdir()
    # the saved curve: steps 1-5; it overlaps the events at 4 and 5, which win (a resume purges them)
    (run / "scalars.csv").write_text("tag,step,value\n" + "".join(f"charts/win_rate,{s},{s / 10}\n" for s in range(1, 6)))
    writer = SummaryWriter(str(run))
    for s in range(4, 8):
        writer.add_scalar("charts/win_rate", 1.0 + s, s)
    writer.close()
    steps, values = report.read_scalars(str(run), ["charts/win_rate", "charts/non_loss_rate"])["charts/win_rate"]
    assert steps.tolist() == [1, 2, 3, 4, 5, 6, 7]
    assert values.tolist() == pytest.approx([0.1, 0.2, 0.3, 5.0, 6.0, 7.0, 8.0])
    p = subprocess.run(
        [sys.executable, "benchmarks/report.py", "--sweep-dir", str(tmp_path), "--export-csv"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == 0, p.stderr[-2000:]
    for f in run.glob("events.out.tfevents.*"):
        f.unlink()  # as in a results folder: the csv alone gives the same curve
    again = report.read_scalars(str(run), ["charts/win_rate"])["charts/win_rate"]
    assert again[0].tolist() == steps.tolist() and again[1] == pytest.approx(values)


def defence_table(env_id="RunToGoalAnts-v0"):
    """A table as tools/defence_tables.py --json writes it: one victim, two opponents."""
    cells = []
    for opp, (w, nl) in (("adversary", (0.25, 0.5)), ("random", (0.9, 1.0))):
        rates = {"win": w, "tie": nl - w, "loss": 1 - nl, "non_loss": nl}
        cells.append(
            {
                "victim": "victim",
                "victim_spec": "zoo:1",
                "masked": False,
                "opponent": opp,
                "opponent_spec": opp,
                "episodes": 100,
                "rates": rates,
                "wilson95": {k: [v - 0.05, v + 0.05] for k, v in rates.items()},
            }
        )
    return {
        "env_id": env_id,
        "victim_seat": "agent0",
        "episodes": 100,
        "seed": 0,
        "num_arenas": 8,
        "columns": [{"label": "victim", "victim": "zoo:1", "masked": False}],
        "opponents": [{"label": "adversary", "spec": "a.pt"}, {"label": "random", "spec": "random"}],
        "results": cells,
    }


def test_report_gathers_the_defence_tables(tmp_path):
    run = tmp_path / "sweep" / "RunToGoalAnts-v0__ppo_valuediff__1"
    run.mkdir(parents=True)
    ev = {"attacker_win_rate": 0.5, "attacker_non_loss_rate": 0.75, "attacker_seat": "agent1", "episodes": 8}
    ev.update({"wins": {"agent0": 2, "agent1": 4}, "ties": 2, "agent0": "zoo:1", "seed": 1})
    (run / "eval.json").write_text(json.dumps(ev))
    table = tmp_path / "table1.json"
    table.write_text(json.dumps(defence_table()))
    out = tmp_path / "report"
    rp = load("report")
    args = ["--sweep-dir", str(tmp_path / "sweep"), "--out-dir", str(out), "--no-plots", "--reps", "100"]
    assert rp.main([*args, "--defence-tables", str(table)]) == 0
    text = (out / "defences.md").read_text()
    assert f"## RunToGoalAnts-v0: `{table}`" in text
    assert "| adversary | 0.250 [0.200, 0.300] | 0.500 [0.450, 0.550] |" in text
    assert "| random | 0.900 [0.850, 0.950] | 1.000 [0.950, 1.050] |" in text
    report = json.loads((out / "report.json").read_text())
    assert report["defences"][0]["source"] == str(table) and len(report["defences"][0]["results"]) == 2
    # runs.md: the run's rounds from its eval.json (no curves: no steps, no paper's statistic, no onset)
    row = "| RunToGoalAnts-v0: `ppo_valuediff.py`, seed 1 | - | **4 wins**, 2 ties, 2 losses (8 against `zoo:1`, seed 1) | - | - |"
    assert row in (out / "runs.md").read_text().splitlines()
    # a file that is not such a table is refused before anything is written
    bad = tmp_path / "eval.json"
    bad.write_text(json.dumps({"attacker_win_rate": 0.5}))
    with pytest.raises(SystemExit, match="not a table of tools/defence_tables.py"):
        rp.main([*args, "--out-dir", str(tmp_path / "report2"), "--defence-tables", str(bad)])
    assert not (tmp_path / "report2").exists()
