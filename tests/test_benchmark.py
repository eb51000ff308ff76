"""The throughput benchmark runs briefly on every view and writes every key (no timing asserted)."""

import json
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
KEYS = ["physics_sps", "env_sps", "naive_env_sps", "env_sps / physics_sps", "env_sps / naive_env_sps"]
TRAIN_KEYS = ["sps", "sps / physics_sps", "peak_rss_mb", "rollout_sps", "wall_s", "hours_per_20M"]
SPLIT = ["rollout_s", "update_s"]  # printed to 0.01 s: may read 0 in this tiny run
SCRIPTS = ["ppo_valuediff.py"]  # one script, K = 2 only: each is a subprocess start


def test_benchmark_writes_every_key(tmp_path):
    out = tmp_path / "out.json"
    r = subprocess.run(
        [
            sys.executable,
            "benchmarks/throughput.py",
            "--env-id",
            "RunToGoalAnts-v0",
            "--num-envs",
            "2",
            "--seconds",
            "0.3",
            "--train-iterations",
            "1",
            "--num-steps",
            "64",
            "--json",
            str(out),
            "--scripts",
            *SCRIPTS,
            "--concurrent",
            "2",
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    result = json.loads(out.read_text())
    for key in KEYS:
        assert key in result and result[key] > 0, key
    assert list(result["train"]) == SCRIPTS
    for t in result["train"].values():
        for key in TRAIN_KEYS:
            assert t[key] > 0, key
        for key in SPLIT:
            assert t[key] >= 0, key
    assert [c["k"] for c in result["concurrent"]] == [2]
    for c in result["concurrent"]:
        assert len(c["per_run_sps"]) == c["k"] and c["aggregate_sps"] == sum(c["per_run_sps"]) > 0
    assert result["victim"] == "zoo:1" and result["num_envs"] == 2
    assert "env_sps" in r.stdout


def test_profile_env_step_names_every_stage():
    r = subprocess.run(
        [sys.executable, "benchmarks/profile_env_step.py", "--env-id", "SumoAnts-v0", "--num-envs", "2", "--steps", "50"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    for stage in ("physics", "victim", "judge", "observe", "refresh", "engine rest", "vector rest"):
        assert f"  {stage} " in r.stdout, stage


def test_update_cost_counts_the_scripts_networks():
    """The update's multiply-adds come from the scripts' own networks: RND reads the raw observation in
    ppo_rnd_raw and the surrogate's last hidden layer in ppo_rnd_victim_aware."""
    sys.path.insert(0, os.path.join(ROOT, "benchmarks"))
    import torch
    import update_cost

    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # small networks: threads only add waiting, more so on a busy machine
    try:
        _check_update_cost(update_cost)
    finally:
        torch.set_num_threads(threads)


def _check_update_cost(update_cost):
    obs_dim, act_dim = 30, 4
    mlp64 = obs_dim * 64 + 64 * 64  # the body of a 64-64 MLP
    for script, rnd_in in (("ppo_valuediff.py", None), ("ppo_rnd_raw.py", obs_dim), ("ppo_rnd_victim_aware.py", 256)):
        mod = update_cost.load(script)
        a = mod.Args()
        trained, forward_only = update_cost.networks(mod, a, obs_dim, act_dim)
        got = {name: update_cost.macs(m) for name, m, _ in trained + forward_only}
        want = {"agent": 2 * mlp64 + 64 * act_dim + 64, "victim_value": obs_dim * 256 + 256 * 256 + 256}
        if rnd_in is not None:
            rnd = rnd_in * a.rnd_hidden + a.rnd_hidden * a.rnd_out
            want.update({"int_critic": mlp64 + 64, "rnd.predictor": rnd, "rnd.target": rnd})
        assert got == want, script
    assert update_cost.replay(trained, forward_only, batch=64, minibatch=32, epochs=1) > 0
