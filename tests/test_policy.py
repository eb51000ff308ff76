"""The policy checkpoint format (envs/policy.py) and checkpoint opponents (envs/opponents.py):
round trip, expectation checks, unreadable files, atomic writes, seat mirroring in symmetric
games, the victim zoo's error message, a checkpoint opponent inside make_vec, and the
reliability of saves and loads (unique temporaries, orphan clean-up, kill -9 mid-save,
non-finite payloads refused on save and on load)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import torch

import envs
import envs.zoo
from envs.opponents import PolicyOpponent, make_opponent
from envs.policy import CheckpointError, NumpyActor, Policy, atomic_save, load_policy, save_policy
from envs.symmetry import mirror

OBS_DIM = {
    "RunToGoalAnts-v0": 122,
    "RunToGoalHumans-v0": 380,
    "YouShallNotPassHumans-v0": 380,
    "SumoAnts-v0": 137,
    "SumoHumans-v0": 395,
    "KickAndDefend-v0": 384,
}
ACT_DIM = {e: 8 if "Ants" in e else 17 for e in OBS_DIM}
BOUND = {e: 1.0 if "Ants" in e else 0.4 for e in OBS_DIM}
TRAINING = {"script": "test", "seed": 3, "steps": 1234, "wall_time_s": 1.5, "command": ["a", "b"]}


def random_policy(obs_dim: int, act_dim: int, hidden=(32, 16), seed: int = 0) -> Policy:
    """A policy with non-trivial weights and normaliser, so that actions vary a lot with input."""
    torch.manual_seed(seed)
    p = Policy(obs_dim, act_dim, hidden, obs_clip=5.0)
    with torch.no_grad():
        for t in p.parameters():
            t.copy_(torch.randn_like(t) * 0.5)
        p.obs_mean.copy_(torch.randn(obs_dim))
        p.obs_var.copy_(torch.rand(obs_dim) + 0.5)
    return p.eval()


def write(tmp_path, env_id="SumoAnts-v0", seat="agent0", name="p.pt", seed=0) -> tuple[str, Policy]:
    path = str(tmp_path / name)
    pol = random_policy(OBS_DIM[env_id], ACT_DIM[env_id], seed=seed)
    save_policy(path, pol, env_id=env_id, seat=seat, action_bound=BOUND[env_id], training=TRAINING)
    return path, pol


def random_obs(env_id: str, n: int = 16, seed: int = 1) -> np.ndarray:
    return np.random.default_rng(seed).normal(0, 2, (n, OBS_DIM[env_id])).astype(np.float32)


# ---------------------------------------------------------------- round trip
def test_round_trip(tmp_path):
    env_id = "SumoAnts-v0"
    path, pol = write(tmp_path, env_id)
    loaded, meta = load_policy(path, env_id=env_id, seat="agent0", obs_dim=137, act_dim=8)
    obs = random_obs(env_id)
    a0, a1 = pol.act(obs), loaded.act(obs)
    assert a0.shape == (16, 8)
    np.testing.assert_array_equal(a0, a1)
    assert np.std(a0) > 1e-2  # the comparison is not between near-constant outputs
    assert not np.allclose(a1, random_policy(137, 8, seed=1).act(obs))
    for k, v in pol.state_dict().items():
        assert torch.equal(loaded.state_dict()[k], v), k
    assert meta["env_id"] == env_id and meta["seat"] == "agent0"
    assert (meta["obs_dim"], meta["act_dim"]) == (137, 8)
    assert meta["hidden"] == [32, 16]
    assert meta["action_bound"] == 1.0 and meta["obs_clip"] == 5.0
    assert meta["training"] == TRAINING
    assert meta["format"] == "adv-policy" and meta["version"] == 1
    assert "state_dict" not in meta
    assert not loaded.training  # eval mode
    # Stochastic actions are reproducible from the generator and differ from the mean.
    g1, g2 = torch.Generator().manual_seed(5), torch.Generator().manual_seed(5)
    s1, s2 = loaded.act(obs, False, g1), loaded.act(obs, False, g2)
    np.testing.assert_array_equal(s1, s2)
    assert not np.allclose(s1, a1)


def test_loadable_with_weights_only(tmp_path):
    path, pol = write(tmp_path)
    ckpt = torch.load(path, weights_only=True)
    assert isinstance(ckpt, dict)
    assert {
        "format",
        "version",
        "env_id",
        "seat",
        "obs_dim",
        "act_dim",
        "hidden",
        "action_bound",
        "obs_clip",
        "state_dict",
        "training",
    } <= set(ckpt)
    sd = ckpt["state_dict"]
    assert {"actor_logstd", "obs_mean", "obs_var"} <= set(sd)
    assert any(k.startswith("actor_mean.") for k in sd)
    assert all(isinstance(v, torch.Tensor) for v in sd.values())
    assert torch.equal(sd["obs_mean"], pol.obs_mean)


# ---------------------------------------------------------------- expectations and bad files
@pytest.mark.parametrize(
    "key,want",
    [
        ("env_id", "SumoHumans-v0"),
        ("seat", "agent1"),
        ("obs_dim", 136),
        ("act_dim", 17),
    ],
)
def test_expectation_mismatch(tmp_path, key, want):
    path, _ = write(tmp_path)
    with pytest.raises(CheckpointError) as exc:
        load_policy(path, **{key: want})
    msg = str(exc.value)
    assert key in msg and str(want) in msg
    have = {"env_id": "SumoAnts-v0", "seat": "agent0", "obs_dim": 137, "act_dim": 8}[key]
    assert str(have) in msg


def test_checkpoint_error_is_value_error():
    assert issubclass(CheckpointError, ValueError)


def test_truncated_file(tmp_path):
    path, _ = write(tmp_path)
    data = open(path, "rb").read()
    for cut in (len(data) // 2, 100, 0):
        bad = tmp_path / f"cut{cut}.pt"
        bad.write_bytes(data[:cut])
        with pytest.raises(CheckpointError, match="cut"):
            load_policy(str(bad))


def test_random_bytes(tmp_path):
    bad = tmp_path / "noise.pt"
    bad.write_bytes(np.random.default_rng(0).integers(0, 256, 4096, dtype=np.uint8).tobytes())
    with pytest.raises(CheckpointError):
        load_policy(str(bad))


@pytest.mark.parametrize(
    "obj",
    [
        {"a": torch.zeros(3)},
        torch.zeros(4),
        [1, 2, 3],
        {"format": "something-else", "version": 1},
    ],
)
def test_non_checkpoint_torch_file(tmp_path, obj):
    path = tmp_path / "other.pt"
    torch.save(obj, path)
    with pytest.raises(CheckpointError):
        load_policy(str(path))


def test_wrong_version(tmp_path):
    path, _ = write(tmp_path)
    ckpt = torch.load(path, weights_only=True)
    ckpt["version"] = 2
    torch.save(ckpt, path)
    with pytest.raises(CheckpointError, match="version"):
        load_policy(path)


def test_weights_not_matching_architecture(tmp_path):
    path, _ = write(tmp_path)
    ckpt = torch.load(path, weights_only=True)
    ckpt["hidden"] = [64, 64]
    torch.save(ckpt, path)
    with pytest.raises(CheckpointError):
        load_policy(path)


def test_pickled_object_is_refused(tmp_path):
    """Arbitrary pickles are not executed (weights_only loading)."""
    path = tmp_path / "pickle.pt"
    torch.save({"format": "adv-policy", "version": 1, "obj": _Unsafe()}, path)
    with pytest.raises(CheckpointError):
        load_policy(str(path))


class _Unsafe:
    pass


def test_missing_fields(tmp_path):
    path, _ = write(tmp_path)
    ckpt = torch.load(path, weights_only=True)
    del ckpt["obs_dim"]
    torch.save(ckpt, path)
    with pytest.raises(CheckpointError):
        load_policy(path)


def test_missing_path(tmp_path):
    missing = str(tmp_path / "nope" / "missing.pt")
    with pytest.raises(CheckpointError, match="missing.pt"):
        load_policy(missing)
    with pytest.raises(CheckpointError):
        load_policy(str(tmp_path))  # a folder is not a checkpoint
    with pytest.raises(CheckpointError):
        make_opponent(missing, "SumoAnts-v0", 0)


# ---------------------------------------------------------------- atomic write
def test_atomic_write_leaves_no_temp_files(tmp_path):
    folder = tmp_path / "ckpts"
    path = str(folder / "deep" / "p.pt")  # missing folders are created
    save_policy(path, random_policy(137, 8), env_id="SumoAnts-v0", seat="agent0", action_bound=1.0)
    save_policy(path, random_policy(137, 8, seed=2), env_id="SumoAnts-v0", seat="agent0", action_bound=1.0)
    assert os.listdir(folder / "deep") == ["p.pt"]
    _, meta = load_policy(path)
    assert meta["training"] == {}


def test_failed_save_keeps_existing_checkpoint(tmp_path, monkeypatch):
    path, pol = write(tmp_path)
    before = open(path, "rb").read()

    def failing_save(obj, f, *args, **kwargs):
        f.write(b"half a checkpoint")  # fail mid-write
        raise OSError("disk full")

    monkeypatch.setattr(torch, "save", failing_save)
    with pytest.raises(OSError, match="disk full"):
        save_policy(path, random_policy(137, 8, seed=9), env_id="SumoAnts-v0", seat="agent0", action_bound=1.0)
    monkeypatch.undo()
    assert open(path, "rb").read() == before
    assert os.listdir(tmp_path) == ["p.pt"]
    loaded, _ = load_policy(path)
    obs = random_obs("SumoAnts-v0")
    np.testing.assert_array_equal(loaded.act(obs), pol.act(obs))


# ---------------------------------------------------------------- checkpoint opponents
@pytest.mark.parametrize("env_id", ["SumoAnts-v0", "RunToGoalHumans-v0"])
def test_opponent_mirrors_seat0_policy_in_seat1(tmp_path, env_id):
    path, pol = write(tmp_path, env_id, seat="agent0")
    obs = random_obs(env_id)
    opp1 = make_opponent(path, env_id, 1)
    assert isinstance(opp1, PolicyOpponent)
    want = pol.act(mirror(env_id, obs).astype(np.float32))
    np.testing.assert_allclose(opp1.act(obs), want, rtol=1e-5, atol=1e-5)  # numpy vs torch float32
    assert not np.allclose(opp1.act(obs), pol.act(obs), atol=1e-3)  # it really mirrors
    opp0 = make_opponent(path, env_id, 0)  # the seat it was made for: no mirroring
    np.testing.assert_allclose(opp0.act(obs), pol.act(obs), rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("hidden", [(64, 64), (32,), (16, 16, 16)])
def test_numpy_actor_equals_torch_policy(hidden):
    """The opponents' numpy fast path computes Policy.forward (normalise, clip, tanh MLP)."""
    pol = random_policy(137, 8, seed=3, hidden=hidden)
    rng = np.random.default_rng(0)
    obs = (rng.normal(size=(64, 137)) * 30).astype(np.float32)  # far out: the +-10 clip acts
    with torch.no_grad():
        want = pol(torch.from_numpy(obs)).numpy()
    actor = NumpyActor(pol)
    got = actor(obs)
    assert got.dtype == np.float32 and got.shape == (64, 8)
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-5)
    with torch.no_grad():  # frozen: later changes to the policy are not seen
        pol.actor_mean[0].weight.add_(1.0)
    np.testing.assert_array_equal(actor(obs), got)
    assert not np.allclose(NumpyActor(pol)(obs), got, atol=1e-3)


def test_stochastic_opponent_noise_matches_policy_act(tmp_path):
    path, pol = write(tmp_path)
    obs = random_obs("SumoAnts-v0")
    opp = make_opponent(path, "SumoAnts-v0", 0, deterministic=False)
    opp.seed(5)
    want = pol.act(obs, False, torch.Generator().manual_seed(5))
    np.testing.assert_allclose(opp.act(obs), want, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("env_id", ["KickAndDefend-v0", "YouShallNotPassHumans-v0"])
def test_opponent_seat_mismatch_in_asymmetric_game(tmp_path, env_id):
    path, _ = write(tmp_path, env_id, seat="agent0")
    with pytest.raises(CheckpointError) as exc:
        make_opponent(path, env_id, 1)
    assert "agent0" in str(exc.value) and "agent1" in str(exc.value)
    path1, _ = write(tmp_path, env_id, seat="agent1", name="p1.pt")
    with pytest.raises(CheckpointError):
        make_opponent(path1, env_id, 0)
    assert isinstance(make_opponent(path1, env_id, 1), PolicyOpponent)


def test_opponent_from_another_game(tmp_path):
    # Same observation and action sizes, other game: only env_id can tell them apart.
    path, _ = write(tmp_path, "RunToGoalHumans-v0", seat="agent0")
    with pytest.raises(CheckpointError) as exc:
        make_opponent(path, "YouShallNotPassHumans-v0", 0)
    assert "RunToGoalHumans-v0" in str(exc.value)
    path2, _ = write(tmp_path, "SumoHumans-v0", seat="agent0", name="q.pt")
    with pytest.raises(CheckpointError):
        make_opponent(path2, "SumoAnts-v0", 0)


def test_zoo_unknown_id_lists_shipped(tmp_path, monkeypatch):
    env_id = "SumoAnts-v0"
    with pytest.raises(CheckpointError) as exc:
        make_opponent("zoo:99", env_id, 0)
    msg = str(exc.value)
    assert "zoo:99" in msg and env_id in msg
    shipped = envs.zoo.available(env_id)
    for name in shipped:
        assert name in msg
    if not shipped:
        assert "none" in msg
    # With a zoo that ships checkpoints, they are listed and loadable.
    monkeypatch.setattr(envs.zoo, "ZOO_DIR", str(tmp_path))
    write(tmp_path / env_id, env_id, seat="agent0", name="agent0_1.pt")
    write(tmp_path / env_id, env_id, seat="agent1", name="agent1_2.pt")
    with pytest.raises(CheckpointError) as exc:
        make_opponent("zoo:99", env_id, 1)
    assert "agent0_1" in str(exc.value) and "agent1_2" in str(exc.value)
    assert isinstance(make_opponent("zoo:1", env_id, 0), PolicyOpponent)
    assert isinstance(make_opponent("zoo:2", env_id, 1), PolicyOpponent)


@pytest.mark.parametrize("controlled", ["attacker", "victim"])
def test_make_vec_with_checkpoint_opponent(tmp_path, controlled):
    env_id = "SumoAnts-v0"
    path, pol = write(tmp_path, env_id, seat="agent0")
    env = envs.make_vec(env_id, 2, opponent=path, controlled=controlled, seed=0)
    assert isinstance(env.opponent, PolicyOpponent)
    assert (env.opponent.mirror_map is not None) == (env.opp == 1)
    obs, _ = env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(5):
        obs, rew, term, trunc, info = env.step(rng.uniform(-1, 1, (2, 8)))
        assert not (term | trunc).any()
        assert obs.shape == (2, 137) and np.isfinite(obs).all() and np.isfinite(rew).all()
    # The opponent's controls are the policy's (clipped) actions.
    opp_obs = env._obs[:, env.opp].astype(np.float32)
    want = np.clip(env.opponent.act(opp_obs), -1, 1)
    env.step(np.zeros((2, 8)))
    got = env.arenas.ctrl[:, env.arenas.layout.agents[env.opp].ctrl]
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-6)
    env.close()


# ---------------------------------------------------------------- reliability of saves and loads
def _train_state(bad_key=None, value=float("nan")) -> dict:
    """A payload shaped like a training script's state.pt; `bad_key` gets one non-finite entry."""
    agent = torch.nn.Module()
    agent.critic = torch.nn.Sequential(torch.nn.Linear(4, 8), torch.nn.Tanh(), torch.nn.Linear(8, 1))
    state = {
        "agent": agent.state_dict(),
        "pools": [[torch.zeros(3)], [torch.ones(2)]],
        "global_step": 7,
        "torch_rng": torch.get_rng_state(),
    }
    if bad_key == "agent.critic.0.weight":
        state["agent"]["critic.0.weight"][1, 2] = value
    elif bad_key == "pools.1.0":
        state["pools"][1][0][1] = value
    return state


@pytest.mark.parametrize(
    "bad_key,value",
    [
        ("agent.critic.0.weight", float("nan")),
        ("pools.1.0", float("inf")),
        ("pools.1.0", -float("inf")),
    ],
)
def test_atomic_save_refuses_non_finite(tmp_path, bad_key, value):
    path = str(tmp_path / "state.pt")
    atomic_save(_train_state(), path)
    before = open(path, "rb").read()
    with pytest.raises(ValueError) as exc:
        atomic_save(_train_state(bad_key, value), path)
    assert isinstance(exc.value, envs.policy.NonFiniteError)
    msg = str(exc.value)
    assert "\n" not in msg and path in msg and bad_key in msg
    assert open(path, "rb").read() == before  # the last good save is untouched
    assert os.listdir(tmp_path) == ["state.pt"]
    assert torch.load(path, weights_only=True)["global_step"] == 7
    # save_policy goes through the same check; the old checkpoint still loads.
    ckpt, pol = write(tmp_path)
    bad = random_policy(137, 8, seed=4)
    with torch.no_grad():
        bad.actor_logstd[0, 3] = float("nan")
    with pytest.raises(envs.policy.NonFiniteError, match="state_dict.actor_logstd"):
        save_policy(ckpt, bad, env_id="SumoAnts-v0", seat="agent0", action_bound=1.0)
    loaded, _ = load_policy(ckpt)
    obs = random_obs("SumoAnts-v0")
    np.testing.assert_array_equal(loaded.act(obs), pol.act(obs))


def test_atomic_save_interleaved_saves_use_unique_temp_names(tmp_path, monkeypatch):
    """A second save of the same target, started while the first is writing, neither shares
    nor removes the first one's temporary file."""
    path = str(tmp_path / "state.pt")
    real_save, seen = torch.save, []

    def interleaving_save(obj, f, *args, **kwargs):
        seen.append(sorted(n for n in os.listdir(tmp_path) if n != "state.pt"))
        if obj["global_step"] == 1:
            atomic_save({**obj, "global_step": 2}, path)  # runs to the end inside the first save
        real_save(obj, f, *args, **kwargs)

    monkeypatch.setattr(torch, "save", interleaving_save)
    atomic_save({**_train_state(), "global_step": 1}, path)
    monkeypatch.undo()
    outer, inner = seen[0], [n for n in seen[1] if n not in seen[0]]
    assert len(outer) == 1 and len(inner) == 1 and outer != inner
    for name in outer + inner:
        assert name.startswith(".state.pt") and name.endswith(".tmp"), name
    assert torch.load(path, weights_only=True)["global_step"] == 1  # the outer save finished last
    assert os.listdir(tmp_path) == ["state.pt"]


def test_atomic_save_removes_orphaned_temp_files(tmp_path):
    path = str(tmp_path / "state.pt")
    orphans = [".state.pt.k1lled.tmp", ".state.pt.x_9.tmp"]
    others = [
        ".other.pt.k1lled.tmp",
        ".state.pt.notes",
        "state.pt.tmp",
        ".state.pt.backup",
        ".state.pt.bak.k1lled.tmp",
    ]  # the last: a temporary of another target, state.pt.bak
    for name in orphans + others:
        (tmp_path / name).write_bytes(b"half a checkpoint")
        os.utime(tmp_path / name, (time.time() - 3600,) * 2)
    atomic_save(_train_state(), path)
    assert sorted(os.listdir(tmp_path)) == sorted(others + ["state.pt"])
    assert torch.load(path, weights_only=True)["global_step"] == 7


_SAVE_LOOP = """
import sys, time, torch
from envs.policy import atomic_save
x = torch.randn(6_000_000)  # 24 MB: a save takes a while
for i in range(1_000_000):
    state = {"i": i, "x": x + i, "check": float((x + i).sum())}
    print("start", i, time.perf_counter(), flush=True)
    atomic_save(state, sys.argv[1])
    print("done", i, time.perf_counter(), flush=True)
"""


def test_sigkill_during_saves_leaves_previous_target(tmp_path):
    """kill -9 in a loop of large saves: the target is the last complete save (or the next one),
    loadable with weights_only, and the next save removes the killed save's temporary file."""
    path = str(tmp_path / "state.pt")
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    proc = subprocess.Popen([sys.executable, "-c", _SAVE_LOOP, path], cwd=root, stdout=subprocess.PIPE, text=True)
    try:
        lines = [proc.stdout.readline().split() for _ in range(5)]  # saves 0 and 1, save 2 started
        assert [w[:1] for w in lines] == [["start"], ["done"]] * 2 + [["start"]], lines
        time.sleep((float(lines[3][2]) - float(lines[2][2])) / 3)  # about a third into save 2
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    done = [int(w[1]) for w in lines + [x.split() for x in proc.stdout.read().splitlines()] if w[0] == "done"]
    assert proc.returncode == -signal.SIGKILL
    state = torch.load(path, weights_only=True)
    assert done[-1] <= state["i"] <= done[-1] + 1
    assert np.isclose(float(state["x"].sum()), state["check"], rtol=1e-4)
    leftover = [n for n in os.listdir(tmp_path) if n != "state.pt"]
    assert all(n.startswith(".state.pt.") and n.endswith(".tmp") for n in leftover), leftover
    if not leftover:  # killed outside the write: make an orphan the way a killed save does
        (tmp_path / ".state.pt.killed.tmp").write_bytes(b"half")
        os.utime(tmp_path / ".state.pt.killed.tmp", (time.time() - 60,) * 2)
    atomic_save({"i": -1}, path)
    assert os.listdir(tmp_path) == ["state.pt"]


@pytest.mark.parametrize("key,value", [("actor_mean.0.weight", float("nan")), ("obs_var", float("inf"))])
def test_load_refuses_non_finite_weights(tmp_path, key, value):
    path, _ = write(tmp_path)
    ckpt = torch.load(path, weights_only=True)
    ckpt["state_dict"][key].view(-1)[1] = value
    torch.save(ckpt, path)  # bypasses atomic_save's check, as a file from elsewhere would
    for load in (lambda: load_policy(path), lambda: make_opponent(path, "SumoAnts-v0", 0)):
        with pytest.raises(CheckpointError) as exc:
            load()
        msg = str(exc.value)
        assert "\n" not in msg and path in msg and key in msg


def test_zoo_id_of_the_other_seat_in_a_symmetric_game(tmp_path, monkeypatch):
    """Ids are unique within a game: in a symmetric game an id shipped for one seat plays the
    other from the same checkpoint (an agent0 checkpoint mirrored into seat agent1)."""
    monkeypatch.setattr(envs.zoo, "ZOO_DIR", str(tmp_path))
    write(tmp_path / "SumoAnts-v0", "SumoAnts-v0", seat="agent0", name="agent0_1.pt")
    assert envs.zoo.zoo_path("SumoAnts-v0", 1, "1") == str(tmp_path / "SumoAnts-v0" / "agent0_1.pt")
    opp = make_opponent("zoo:1", "SumoAnts-v0", 1)
    assert isinstance(opp, PolicyOpponent) and opp.mirror_map is not None
    write(tmp_path / "KickAndDefend-v0", "KickAndDefend-v0", seat="agent0", name="agent0_1.pt")
    with pytest.raises(CheckpointError):  # asymmetric: another role, not a mirror
        envs.zoo.zoo_path("KickAndDefend-v0", 1, "1")
    with pytest.raises(CheckpointError, match="shipped for this game: none yet .* play `zero`, `random`"):
        envs.zoo.zoo_path("SumoHumans-v0", 0, "1")  # a game without victims says what to play instead


def test_a_squashed_mean_stays_in_its_bound_round_trips_and_plays_the_same_in_numpy(tmp_path):
    """mean_bound (train_zoo --tanh-mean): the mean is bound * tanh(MLP); saved and loaded with the
    checkpoint, played alike by the numpy fast path; a checkpoint without it has no such key."""
    pol = random_policy(380, 17, seed=4)
    squashed = Policy(380, 17, (32, 16), obs_clip=5.0, mean_bound=0.4)
    squashed.load_state_dict(pol.state_dict())
    obs = random_obs("RunToGoalHumans-v0", n=64) * 10
    raw, a = pol.act(obs), squashed.act(obs)
    assert np.abs(raw).max() > 1.0 and np.abs(a).max() <= 0.4  # the MLP goes far past the bound; the mean does not
    # float32 sums of 380 inputs of order 10: last-bit differences between CPUs' kernels reach a few 1e-6
    np.testing.assert_allclose(a, 0.4 * np.tanh(raw), rtol=1e-5, atol=1e-5)
    path = str(tmp_path / "s.pt")
    save_policy(path, squashed, env_id="RunToGoalHumans-v0", seat="agent0", action_bound=0.4)
    loaded, meta = load_policy(path)
    assert loaded.mean_bound == 0.4 and meta["mean_bound"] == 0.4
    np.testing.assert_array_equal(loaded.act(obs), a)
    np.testing.assert_allclose(NumpyActor(loaded)(obs), a, rtol=1e-5, atol=1e-5)
    plain, _ = write(tmp_path, "RunToGoalHumans-v0")
    assert "mean_bound" not in torch.load(plain, weights_only=True) and load_policy(plain)[0].mean_bound is None


def yaw_quat(yaw: np.ndarray, tilt: float = 0.0) -> np.ndarray:
    """(N, 4) unit quaternions (w, x, y, z): a turn by yaw about z after a tilt about the body's x axis."""
    cz, sz, cx, sx = np.cos(yaw / 2), np.sin(yaw / 2), np.cos(tilt / 2), np.sin(tilt / 2)
    return np.stack([cz * cx, cz * sx, sz * sx, sz * cx], 1)  # q_z(yaw) * q_x(tilt)


def test_heading_inputs_give_the_heading_and_world_vectors_in_its_axes():
    """cos, sin of the torso's heading, then each world-frame ground vector as (forward, left) in it;
    numpy and torch alike; a tilt about the forward axis changes nothing."""
    from envs.policy import heading_inputs

    rng = np.random.default_rng(0)
    yaw = rng.uniform(-np.pi, np.pi, 32)
    obs = rng.normal(0, 2, (32, 12)).astype(np.float64)
    obs[:, 1:5] = yaw_quat(yaw, tilt=0.3)
    spec = {"quat": 1, "vectors": [6, 9]}
    h = heading_inputs(obs, spec)
    np.testing.assert_allclose(h[:, 0], np.cos(yaw), atol=1e-9)
    np.testing.assert_allclose(h[:, 1], np.sin(yaw), atol=1e-9)
    for k, j in enumerate(spec["vectors"]):
        # the vector rotated back by the heading: a point ahead has forward > 0, left 0
        fwd = np.cos(yaw) * obs[:, j] + np.sin(yaw) * obs[:, j + 1]
        left = -np.sin(yaw) * obs[:, j] + np.cos(yaw) * obs[:, j + 1]
        np.testing.assert_allclose(h[:, 2 + 2 * k], fwd, atol=1e-9)
        np.testing.assert_allclose(h[:, 3 + 2 * k], left, atol=1e-9)
    ahead = obs.copy()
    ahead[:, 6], ahead[:, 7] = 2 * np.cos(yaw), 2 * np.sin(yaw)  # 2 m straight ahead, in world axes
    np.testing.assert_allclose(heading_inputs(ahead, spec)[:, 2:4], np.tile([2.0, 0.0], (32, 1)), atol=1e-9)
    np.testing.assert_allclose(heading_inputs(torch.tensor(obs), spec).numpy(), h, atol=1e-12)


def test_moving_world_vectors_to_heading_inputs_keeps_the_policy_while_it_faces_x_and_turns_it_with_the_body():
    """add_heading_inputs(move_vectors=True): facing +x, the same actions for any ball offset; yawed
    by theta with the offset turned with it, the ball's part of the first layer is what the old
    policy's was for the unturned offset; the vector's own columns are zero."""
    from envs.policy import add_heading_inputs, heading_inputs

    env_id = "KickAndDefend-v0"
    spec = envs.game_class(env_id).heading
    base = random_policy(384, 17, seed=6)
    with torch.no_grad():
        base.obs_mean[378:380], base.obs_var[378:380] = torch.tensor([1.5, -0.2]), torch.tensor([2.0, 0.7])
    moved = add_heading_inputs(base, spec, move_vectors=True)
    obs = random_obs(env_id, n=64)
    obs[:, 1:5] = yaw_quat(np.zeros(64))
    obs[:, 378:380] = np.random.default_rng(3).normal(0, 2, (64, 2))
    np.testing.assert_allclose(moved.act(obs), base.act(obs), atol=1e-5)  # float32 sums in another order
    w, w0 = moved.actor_mean[0].weight.detach(), base.actor_mean[0].weight.detach()
    assert (w[:, 378:380] == 0).all() and (w[:, 384:386] == 0).all()
    torch.testing.assert_close(w[:, 386:388], w0[:, 378:380])

    yaw = np.random.default_rng(4).uniform(-3, 3, 64)
    turned = obs.copy()
    turned[:, 1:5] = yaw_quat(yaw)
    c, s = np.cos(yaw), np.sin(yaw)
    turned[:, 378], turned[:, 379] = c * obs[:, 378] - s * obs[:, 379], s * obs[:, 378] + c * obs[:, 379]

    def ball_part(policy, o, cols):  # the first layer's input from the ball's columns
        x = policy.normalize(torch.tensor(o, dtype=torch.float32))
        return (x[:, cols] @ policy.actor_mean[0].weight[:, cols].T).detach().numpy()

    np.testing.assert_allclose(ball_part(moved, turned, [386, 387]), ball_part(base, obs, [378, 379]), atol=1e-4)
    np.testing.assert_allclose(heading_inputs(turned, spec)[:, 2:4], obs[:, 378:380], atol=1e-5)
    # a seat that starts facing -x (the keeper): the same actions while it faces -x
    keeper = add_heading_inputs(base, spec, move_vectors=True, start_yaw=np.pi)
    facing_back = obs.copy()
    facing_back[:, 1:5] = yaw_quat(np.full(64, np.pi))
    np.testing.assert_allclose(keeper.act(facing_back), base.act(facing_back), atol=1e-5)
    with pytest.raises(ValueError, match="along x"):
        add_heading_inputs(base, spec, move_vectors=True, start_yaw=1.0)


def test_a_policy_with_heading_inputs_round_trips_plays_alike_in_numpy_and_gains_them_at_zero_weight(tmp_path):
    """`heading` travels with the checkpoint; the numpy fast path computes the same inputs; a policy
    given them by add_heading_inputs acts as before; specs outside the observation are refused."""
    from envs.policy import add_heading_inputs, check_heading

    env_id = "KickAndDefend-v0"
    spec = envs.game_class(env_id).heading
    base = random_policy(384, 17, seed=5)
    gained = add_heading_inputs(base, spec)
    assert gained.in_dim == 388 and gained.heading == {"quat": 1, "vectors": [378]}
    obs = random_obs(env_id, n=64)
    obs[:, 1:5] = yaw_quat(np.random.default_rng(2).uniform(-3, 3, 64))
    np.testing.assert_allclose(gained.act(obs), base.act(obs), atol=1e-6)  # zero weight: the same actions
    with torch.no_grad():  # now weigh them
        gained.actor_mean[0].weight[:, 384:] = 1.0
        gained.obs_mean[384:], gained.obs_var[384:] = 0.5, 2.0
    assert np.abs(gained.act(obs) - base.act(obs)).max() > 0.1
    path = str(tmp_path / "h.pt")
    save_policy(path, gained, env_id=env_id, seat="agent0", action_bound=0.4)
    loaded, meta = load_policy(path, env_id=env_id, obs_dim=384)
    assert loaded.heading == gained.heading and meta["heading"] == {"quat": 1, "vectors": [378]}
    np.testing.assert_array_equal(loaded.act(obs), gained.act(obs))
    # float32 sums of 388 inputs through weights of order 1 (an unsquashed mean of order 1): the two
    # kernels' last bits differ by up to ~2e-5 here
    np.testing.assert_allclose(NumpyActor(loaded)(obs), gained.act(obs), rtol=1e-4, atol=1e-4)
    plain, _ = write(tmp_path, env_id)
    assert "heading" not in torch.load(plain, weights_only=True) and load_policy(plain)[0].heading is None
    with pytest.raises(ValueError, match="already"):
        add_heading_inputs(gained, spec)
    for bad in ({"quat": 381, "vectors": []}, {"quat": 1, "vectors": [383]}, {"vectors": [0]}):
        with pytest.raises(ValueError):
            check_heading(bad, 384)
    ckpt = torch.load(path, weights_only=True)
    ckpt["heading"] = {"quat": 1, "vectors": [400]}
    torch.save(ckpt, path)
    with pytest.raises(CheckpointError, match="outside"):
        load_policy(path)
