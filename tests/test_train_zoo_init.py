"""train_zoo.py --init-policies: one game's policy starts another's, with the same observation
entries (a RunToGoalHumans runner starts YouShallNotPass's runner, mirrored into seat agent1) or
with the entries of the same name carried over (SumoHumans, KickAndDefend)."""

import os
import shutil
import sys

import numpy as np
import pytest
import torch

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

import envs  # noqa: E402
from envs.core import Arenas  # noqa: E402
from envs.opponents import make_opponent  # noqa: E402
from envs.policy import CheckpointError, Policy, save_policy  # noqa: E402
from envs.symmetry import fold_mirror, mirror  # noqa: E402
from tests.test_attacks import load, run_script  # noqa: E402

HIDDEN = (16, 16)


def random_policy(obs_dim, act_dim, seed=0):
    torch.manual_seed(seed)
    p = Policy(obs_dim, act_dim, HIDDEN)
    with torch.no_grad():
        p.obs_mean.normal_()
        p.obs_var.uniform_(0.5, 2.0)
        for w in p.actor_mean.parameters():
            w.normal_(0, 0.3)
    return p.eval()


@pytest.fixture(scope="module")
def rtg_runner(tmp_path_factory):
    path = tmp_path_factory.mktemp("init") / "rtgh_agent0.pt"
    save_policy(
        str(path),
        random_policy(380, 17),
        env_id="RunToGoalHumans-v0",
        seat="agent0",
        action_bound=0.4,
        training={"script": "test"},
    )
    return str(path)


def seat_obs(env_id, seat, steps=5):
    """Raw observations of `seat` in 4 arenas of env_id after a few random steps."""
    a = Arenas(envs.game_class(env_id)(), 4, nthread=1)
    a.seed(range(4))
    obs = a.reset()
    rng = np.random.default_rng(0)
    for _ in range(steps):
        obs = a.step(*(rng.uniform(-0.4, 0.4, (4, d)) for d in a.act_dims))[0]
    return obs[:, seat].astype(np.float32)


def test_fold_mirror_acts_on_raw_seat1_obs_as_the_policy_on_their_mirror():
    p = random_policy(380, 17)
    x = seat_obs("RunToGoalHumans-v0", 1)
    folded = fold_mirror(p, "RunToGoalHumans-v0")
    np.testing.assert_allclose(folded.act(x), p.act(mirror("RunToGoalHumans-v0", x)), atol=1e-5)
    assert not np.allclose(p.act(x), folded.act(x))  # the mirror matters


def test_init_policy_maps_a_runtogoal_runner_onto_youshallnotpass_seats(rtg_runner, monkeypatch):
    tz = load("train_zoo")
    x = seat_obs("YouShallNotPassHumans-v0", 1)
    runner, carried, samples, new = tz.init_policy(rtg_runner, "YouShallNotPassHumans-v0", 1, 17, HIDDEN)
    assert carried is None and new == []  # the same entries in the same places
    assert samples is None  # the fixture's checkpoint has no step count
    # the runner plays as the RunToGoalHumans policy plays seat agent1 there (mirrored by the evaluator)
    as_rtg_seat1 = make_opponent(rtg_runner, "RunToGoalHumans-v0", 1)
    np.testing.assert_allclose(runner.act(x), as_rtg_seat1.act(x), atol=1e-5)
    blocker, *_ = tz.init_policy(rtg_runner, "YouShallNotPassHumans-v0", 0, 17, HIDDEN)  # agent0: as saved
    x0 = seat_obs("YouShallNotPassHumans-v0", 0)
    np.testing.assert_allclose(blocker.act(x0), random_policy(380, 17).act(x0), atol=1e-6)
    with pytest.raises(CheckpointError, match="hidden"):
        tz.init_policy(rtg_runner, "YouShallNotPassHumans-v0", 1, 17, (64, 64))
    with pytest.raises(CheckpointError, match="act_dim 17, but 8"):
        tz.init_policy(rtg_runner, "SumoAnts-v0", 0, 8, HIDDEN)
    ysnp = envs.game_class("YouShallNotPassHumans-v0")
    monkeypatch.setattr(ysnp, "starts", (ysnp.starts[0], (*ysnp.starts[1][:3], 0.0)))  # the runner facing +x
    with pytest.raises(CheckpointError, match="starts facing another way"):
        tz.init_policy(rtg_runner, "YouShallNotPassHumans-v0", 1, 17, HIDDEN)
    monkeypatch.undo()
    monkeypatch.setattr(envs.game_class("YouShallNotPassHumans-v0"), "obs_names", None)  # unnamed entries
    with pytest.raises(CheckpointError, match="not named as"):
        tz.init_policy(rtg_runner, "YouShallNotPassHumans-v0", 1, 17, HIDDEN)
    monkeypatch.setattr(envs.game_class("YouShallNotPassHumans-v0"), "obs_names", tuple(f"x{k}" for k in range(380)))
    with pytest.raises(CheckpointError, match="shares no observation entry"):
        tz.init_policy(rtg_runner, "YouShallNotPassHumans-v0", 1, 17, HIDDEN)


def named_obs(env_id, seat):
    """{entry name: (4,) values} of `seat`'s raw observations in env_id (seat_obs)."""
    return dict(zip(envs.game_class(env_id).obs_names, seat_obs(env_id, seat).T))


@pytest.mark.parametrize("env_id, seat", [("SumoHumans-v0", 0), ("KickAndDefend-v0", 0), ("KickAndDefend-v0", 1)])
def test_init_policy_carries_a_runtogoal_policy_over_to_another_layout_by_entry_name(rtg_runner, env_id, seat):
    """On another game's observations the started policy acts as the RunToGoalHumans policy (as it
    plays that seat) on the same quantities (the entries of the same name, less the game's
    offsets: Sumo's heights above its ring's floor), with the entries the game lacks at their
    mean: the carried-over weights and statistics are those of the right entries."""
    tz = load("train_zoo")
    policy, carried, _, new = tz.init_policy(rtg_runner, env_id, seat, 17, HIDDEN)
    src, dst = envs.game_class("RunToGoalHumans-v0"), envs.game_class(env_id)
    shared = set(src.obs_names) & set(dst.obs_names)
    assert carried == len(shared) == (380 if env_id.startswith("Sumo") else 376)  # KickAndDefend: no own or opponent x, y
    assert [dst.obs_names[j] for j in new] == [n for n in dst.obs_names if n not in shared]
    x = seat_obs(env_id, seat)
    played = make_opponent(rtg_runner, "RunToGoalHumans-v0", seat)  # seat 1: mirrored
    values = named_obs(env_id, seat)
    x_src = np.zeros((4, 380), np.float32)
    for k, name in enumerate(src.obs_names):
        x_src[:, k] = values[name] - dst.obs_offsets.get(name, 0.0) if name in shared else np.nan
    if seat == 1:  # what the mirrored policy sees: the dropped entries at the mean of the folded statistics
        folded = fold_mirror(random_policy(380, 17), "RunToGoalHumans-v0")
        mean = folded.obs_mean.numpy()
    else:
        mean = random_policy(380, 17).obs_mean.numpy()
    x_src = np.where(np.isnan(x_src), mean, x_src)
    np.testing.assert_allclose(policy.act(x), played.act(x_src), atol=1e-5)
    # the check has teeth: the shared entries matter (and Sumo's offsets: a height 0.5 m off moves the actions)
    y = x.copy()
    y[:, [dst.obs_names.index(n) for n in sorted(shared)][:50]] += 1.0
    assert not np.allclose(policy.act(y), policy.act(x), atol=1e-4)
    assert not dst.obs_offsets or not np.allclose(
        played.act(x_src + 0.5 * np.isin(src.obs_names, list(dst.obs_offsets))), played.act(x_src), atol=1e-4
    )


def test_obs_names_name_what_the_entries_hold():
    """Every game names each entry once; own and opponent qpos / qvel entries hold those values."""
    for env_id in envs.ENV_IDS:
        game = envs.game_class(env_id)
        assert len(game.obs_names) == len(set(game.obs_names)) == game.obs_dim, env_id
        a = Arenas(game(), 2, nthread=1)
        a.seed(range(2))
        obs = a.reset()
        rng = np.random.default_rng(0)
        for _ in range(3):
            obs = a.step(*(rng.uniform(-0.4, 0.4, (2, d)) for d in a.act_dims))[0]
        for seat in (0, 1):
            named = dict(zip(game.obs_names, obs[:, seat].T))
            for who, i in (("own", seat), ("opponent", 1 - seat)):
                q = a.agent_qpos(i)
                for k in range(q.shape[1]):
                    if f"{who} qpos[{k}]" in named:
                        np.testing.assert_allclose(named[f"{who} qpos[{k}]"], q[:, k], err_msg=f"{env_id} {who} qpos[{k}]")
            v = a.agent_qvel(seat)
            for k in range(v.shape[1]):
                np.testing.assert_allclose(named[f"own qvel[{k}]"], v[:, k], err_msg=env_id)
            for k in range(2):
                if f"opponent xy - own xy[{k}]" in named:
                    rel = a.agent_qpos(1 - seat)[:, k] - a.agent_qpos(seat)[:, k]
                    np.testing.assert_allclose(named[f"opponent xy - own xy[{k}]"], rel, atol=1e-12, err_msg=env_id)
        assert "own qpos[2]" in game.obs_names and "opponent qpos[2]" in game.obs_names


def test_train_zoo_starts_both_roles_from_the_checkpoint_and_refuses_bad_ones(rtg_runner, tmp_path):
    common = [
        "--env-id",
        "YouShallNotPassHumans-v0",
        "--num-envs",
        "4",
        "--num-steps",
        "32",
        "--num-minibatches",
        "2",
        "--update-epochs",
        "1",
        "--total-timesteps",
        "128",
        "--hidden",
        *map(str, HIDDEN),
    ]
    start = tmp_path / "start.pt"
    shutil.copy(rtg_runner, start)
    ok = ["--init-policies", str(start), str(start), "--start-logstd", "-2.0", "--run-dir", str(tmp_path / "ok")]
    p = run_script("train_zoo", *common, *ok)
    assert p.returncode == 0, p.stderr[-2000:]
    assert f"role 0: actor and observation statistics from {start}" in p.stdout
    assert f"role 1: actor and observation statistics from {start}" in p.stdout
    assert random_policy(380, 17).actor_logstd.abs().max() == 0  # the start's own std: 1
    for seat in (0, 1):  # --start-logstd replaced it (one Adam step on)
        policy, _ = envs.policy.load_policy(str(tmp_path / "ok" / f"policy_agent{seat}.pt"))
        np.testing.assert_allclose(policy.actor_logstd.detach().numpy(), -2.0, atol=0.01)
    start.unlink()  # a resumed run goes on from its own state: the starting checkpoint is not needed again
    p = run_script("train_zoo", "--resume", str(tmp_path / "ok" / "state.pt"), "--total-timesteps", "256")
    assert p.returncode == 0 and "actor and observation statistics" not in p.stdout, p.stdout[-1000:] + p.stderr[-2000:]
    for args, message in (
        (["--init-policies", rtg_runner], "error: --init-policies needs 2 entries"),
        (["--init-policies", "-", str(tmp_path / "missing.pt")], f"error: --init-policies {tmp_path / 'missing.pt'}"),
        (["--start-logstd", "-2.0"], "error: --start-logstd replaces the std of --init-policies"),
        (["--init-policies", "-", "-", "--start-logstd", "-2.0"], "error: --start-logstd replaces"),
    ):
        p = run_script("train_zoo", *common, *args, "--run-dir", str(tmp_path / "bad"))
        err = (p.stdout + p.stderr).strip()
        assert p.returncode != 0 and err.startswith(message), err[-1000:]
        assert not (tmp_path / "bad").exists()


def test_tanh_mean_squashes_both_roles_into_their_bound_and_refuses_a_plain_start(rtg_runner, tmp_path):
    """--tanh-mean: the saved policies carry mean_bound (the humanoid's 0.4) and act within it
    (and start from --init-logstd);
    starting such a run from a policy without a squashed mean is refused."""
    common = ["--env-id", "YouShallNotPassHumans-v0", "--num-envs", "4", "--num-steps", "32", "--num-minibatches", "2"]
    common += ["--update-epochs", "1", "--total-timesteps", "128", "--hidden", *map(str, HIDDEN), "--tanh-mean"]
    p = run_script("train_zoo", *common, "--init-logstd", "-1.6", "--run-dir", str(tmp_path / "t"))
    assert p.returncode == 0, p.stderr[-2000:]
    for seat in (0, 1):
        policy, meta = envs.policy.load_policy(str(tmp_path / "t" / f"policy_agent{seat}.pt"))
        assert meta["mean_bound"] == 0.4
        np.testing.assert_allclose(policy.actor_logstd.detach().numpy(), -1.6, atol=0.01)  # --init-logstd, two Adam steps on
        with torch.no_grad():  # weights pushed far out: the MLP's output leaves the bound, the mean does not
            policy.actor_mean[-1].weight.mul_(1e4)
        a = policy.act(seat_obs("YouShallNotPassHumans-v0", seat))
        assert 0.39 < np.abs(a).max() <= np.float32(0.4)  # within float32 rounding
    p = run_script("train_zoo", *common, "--init-policies", rtg_runner, "-", "--run-dir", str(tmp_path / "bad"))
    err = (p.stdout + p.stderr).strip()
    assert p.returncode != 0 and "has no squashed mean, but --tanh-mean is on" in err, err[-1000:]
    assert not (tmp_path / "bad").exists()


def test_start_statistics_keep_their_weight_and_new_inputs_take_the_games_own(tmp_path):
    """The carried observation statistics weigh as many samples as the start policy's run had
    trained for (with a rollout's weight they drifted, and a walking runner fell at every round
    with the actor frozen); the inputs the start policy lacks (KickAndDefend's ball) take the
    first rollout's mean and variance instead of staying at 0 and 1."""
    start = tmp_path / "rtgh.pt"
    p0 = random_policy(380, 17)
    save_policy(str(start), p0, env_id="RunToGoalHumans-v0", seat="agent0", action_bound=0.4, training={"global_step": 10**7})
    args = ["--env-id", "KickAndDefend-v0", "--num-envs", "4", "--num-steps", "32", "--num-minibatches", "2"]
    args += ["--update-epochs", "1", "--total-timesteps", "128", "--hidden", *map(str, HIDDEN)]
    p = run_script("train_zoo", *args, "--init-policies", str(start), str(start), "--run-dir", str(tmp_path / "kd"))
    assert p.returncode == 0, p.stderr[-2000:]
    assert "statistics weigh 10000000 samples" in p.stdout
    state = torch.load(str(tmp_path / "kd" / "state.pt"), weights_only=True)
    kd, rtg = envs.game_class("KickAndDefend-v0"), envs.game_class("RunToGoalHumans-v0")
    src = {n: k for k, n in enumerate(rtg.obs_names)}
    rollout = 4 // 2 * 32
    for r in (0, 1):
        rms = state["obs_rms"][r]
        assert float(rms["count"]) == pytest.approx(10**7 + rollout)
        mean, var = rms["mean"].numpy(), rms["var"].numpy()
        start_mean = (p0 if r == 0 else fold_mirror(p0, "RunToGoalHumans-v0")).obs_mean.double().numpy()
        for j, name in enumerate(kd.obs_names):
            if name in src:  # moved by at most a rollout's share of the way
                shift = abs(mean[j] - start_mean[src[name]] - kd.obs_offsets.get(name, 0.0))
                assert shift < 1e-3 * (1 + abs(start_mean[src[name]])), name
        ball_z = kd.obs_names.index("ball z")
        assert 0.0 < mean[ball_z] < 1.0 and var[ball_z] < 0.5  # the ball's own height, not the prior's 0 and 1


def kd_start_policies(tmp_path):
    """(kicker, keeper, common args): random KickAndDefend start policies in world frame, and a tiny run's flags."""
    kd = envs.game_class("KickAndDefend-v0")
    start, keeper = tmp_path / "kd.pt", tmp_path / "keeper.pt"
    save_policy(str(start), random_policy(kd.obs_dim, 17), env_id="KickAndDefend-v0", seat="agent0", action_bound=0.4)
    save_policy(str(keeper), random_policy(kd.obs_dim, 17, seed=1), env_id="KickAndDefend-v0", seat="agent1", action_bound=0.4)
    common = ["--env-id", "KickAndDefend-v0", "--num-envs", "4", "--num-steps", "32", "--num-minibatches", "2"]
    common += ["--update-epochs", "1", "--total-timesteps", "128", "--hidden", *map(str, HIDDEN)]
    return start, keeper, common


def assert_refused_in_one_line(common, args, message, run_dir):
    """train_zoo with these flags exits non-zero with a one-line error starting with `message`, writing nothing."""
    p = run_script("train_zoo", *common, *args, "--run-dir", str(run_dir))
    err = (p.stdout + p.stderr).strip()
    assert p.returncode != 0 and err.startswith(message) and len(err.splitlines()) == 1, err[-1000:]
    assert not run_dir.exists()


def test_heading_inputs_start_at_zero_weight_take_the_games_statistics_and_are_refused_where_missing(tmp_path):
    """--heading-inputs: a KickAndDefend start policy gains the game's heading inputs at zero weight
    (envs.policy.add_heading_inputs, tested in test_policy.py), their statistics are the first rollout's, the checkpoints carry
    the spec and a resumed run keeps it; a game without them, or a start policy that has them
    where the run has not, is refused in one line before anything is written."""
    kd = envs.game_class("KickAndDefend-v0")
    start, keeper, common = kd_start_policies(tmp_path)
    run = tmp_path / "h"
    p = run_script("train_zoo", *common, "--heading-inputs", "--init-policies", str(start), str(keeper), "--run-dir", str(run))
    assert p.returncode == 0, p.stderr[-2000:]
    assert "(and 4 heading inputs at zero weight)" in p.stdout
    state = torch.load(str(run / "state.pt"), weights_only=True)
    for r in (0, 1):
        mean, var = state["obs_rms"][r]["mean"].numpy(), state["obs_rms"][r]["var"].numpy()
        assert mean.shape == (kd.obs_dim + 4,)
        assert (1 - 2 * r) * mean[384] > 0.5 and abs(mean[385]) < 0.3  # cos, sin: the kicker faces +x, the keeper -x
        assert 0.0 < var[386] < 20.0 and var[384] < 0.1  # the ball's offset spreads; the heading hardly
        policy, meta = envs.policy.load_policy(str(run / f"policy_agent{r}.pt"))
        assert policy.heading == {"quat": 1, "vectors": [378]} == meta["heading"]
        assert policy.actor_mean[0].weight.shape[1] == kd.obs_dim + 4
    p = run_script("train_zoo", "--resume", str(run / "state.pt"), "--total-timesteps", "256")
    assert p.returncode == 0, p.stderr[-2000:]
    assert envs.policy.load_policy(str(run / "policy_agent0.pt"))[0].heading is not None
    for args, message in (
        (["--env-id", "SumoHumans-v0", "--heading-inputs"], "error: --heading-inputs: SumoHumans-v0 has none"),
        (["--init-policies", str(run / "policy_agent0.pt"), "-"], "error: --init-policies"),
    ):
        assert_refused_in_one_line(common, args, message, tmp_path / "bad")


def test_heading_from_world_moves_each_seats_vectors_to_its_heading_inputs(tmp_path):
    """--heading-from-world: init_policy moves the ball's weights to the heading-frame inputs, negated
    for the keeper, who starts facing -x; only the cosine and sine take the first rollout's
    statistics; the flag without --heading-inputs or a start policy is refused in one line."""
    tz = load("train_zoo")
    kd = envs.game_class("KickAndDefend-v0")
    heading = kd.heading
    for seat, sign in ((0, 1.0), (1, -1.0)):
        path = str(tmp_path / f"p{seat}.pt")
        p0 = random_policy(kd.obs_dim, 17, seed=seat)
        save_policy(path, p0, env_id="KickAndDefend-v0", seat=f"agent{seat}", action_bound=0.4)
        moved, carried, _, new = tz.init_policy(path, "KickAndDefend-v0", seat, 17, HIDDEN, False, heading, True)
        assert carried is None and new == [384, 385]
        w, w0 = moved.actor_mean[0].weight.detach(), p0.actor_mean[0].weight.detach()
        torch.testing.assert_close(w[:, 386:388], sign * w0[:, 378:380])
        assert (w[:, 378:380] == 0).all()
        _, _, _, plain_new = tz.init_policy(path, "KickAndDefend-v0", seat, 17, HIDDEN, False, heading)
        assert plain_new == [384, 385, 386, 387]
    common = ["--env-id", "KickAndDefend-v0", "--num-envs", "4", "--num-steps", "32", "--total-timesteps", "128"]
    for args in (["--heading-from-world", "--init-policies", path, path], ["--heading-inputs", "--heading-from-world"]):
        p = run_script("train_zoo", *common, *args, "--run-dir", str(tmp_path / "bad"))
        err = (p.stdout + p.stderr).strip()
        assert p.returncode != 0 and err.startswith("error: --heading-from-world") and len(err.splitlines()) == 1, err
        assert not (tmp_path / "bad").exists()


def test_ego_frame_keeps_a_kickers_weights_travels_with_its_checkpoints(tmp_path):
    """--ego-frame: a world-frame kicker starts an ego-frame one with its weights (the heading's
    cosine and sine new, at zero weight), and a world-frame keeper (it starts facing -x) one with
    its weights turned to match (tests/test_ego_frame.py); the checkpoints carry the ego spec, a
    resume keeps it and its policy plays alike in numpy, a resume with --target-inputs gives the
    kicker's (not the keeper's) the target rule; --heading-inputs beside it, a game without an ego
    frame, --target-inputs without it or in a game without the rule are refused in one line before
    anything is written."""
    kd = envs.game_class("KickAndDefend-v0")
    start, keeper, common = kd_start_policies(tmp_path)
    run = tmp_path / "ego"
    p = run_script("train_zoo", *common, "--ego-frame", "--init-policies", str(start), str(keeper), "--run-dir", str(run))
    assert p.returncode == 0, p.stderr[-2000:]
    assert p.stdout.count("(and 2 heading inputs at zero weight)") == 2
    policy, meta = envs.policy.load_policy(str(run / "policy_agent0.pt"))
    assert policy.heading == kd.ego_heading == meta["heading"] and policy.in_dim == kd.obs_dim + 2
    assert envs.policy.load_policy(str(run / "policy_agent1.pt"))[0].heading == kd.ego_heading
    p = run_script("train_zoo", "--resume", str(run / "state.pt"), "--total-timesteps", "256")
    assert p.returncode == 0, p.stderr[-2000:]
    resumed = envs.policy.load_policy(str(run / "policy_agent0.pt"))[0]
    assert resumed.heading == kd.ego_heading
    obs = seat_obs("KickAndDefend-v0", 0)
    np.testing.assert_allclose(envs.policy.NumpyActor(resumed)(obs), resumed.act(obs), rtol=1e-4, atol=1e-4)
    # --target-inputs switched on in a resume: the kicker's spec gains the rule, the keeper's stays
    p = run_script("train_zoo", "--resume", str(run / "state.pt"), "--total-timesteps", "384", "--target-inputs")
    assert p.returncode == 0, p.stderr[-2000:]
    kicker, meta = envs.policy.load_policy(str(run / "policy_agent0.pt"))
    assert kicker.heading == kd.ego_heading | {"target": kd.target} == meta["heading"]
    assert envs.policy.load_policy(str(run / "policy_agent1.pt"))[0].heading == kd.ego_heading
    np.testing.assert_allclose(envs.policy.NumpyActor(kicker)(obs), kicker.act(obs), rtol=1e-4, atol=1e-4)
    for args, message in (
        (["--ego-frame", "--heading-inputs"], "error: --ego-frame: --heading-inputs"),
        (["--ego-frame", "--env-id", "SumoHumans-v0"], "error: --ego-frame: SumoHumans-v0 has no ego frame"),
        (["--target-inputs"], "error: --target-inputs refines --ego-frame"),
        (["--target-inputs", "--env-id", "SumoHumans-v0"], "error: --target-inputs: SumoHumans-v0 has no target rule"),
    ):
        assert_refused_in_one_line(common, args, message, tmp_path / "bad")


def test_bearing_frame_points_the_kickers_frame_at_the_target_and_travels_with_its_checkpoint(tmp_path):
    """--bearing-frame W --bearing-yaw Y (with --target-inputs): the kicker's spec turns its frame
    toward the target rule's point (ego["toward"], tests/test_ego_frame.py), the keeper's stays the
    heading frame; the checkpoint carries it and plays alike in numpy; without --target-inputs it
    is refused in one line before anything is written."""
    kd = envs.game_class("KickAndDefend-v0")
    start, keeper, common = kd_start_policies(tmp_path)
    run, flags = tmp_path / "bearing", ["--ego-frame", "--target-inputs", "--bearing-frame", "0.35", "--bearing-yaw", "0.47"]
    p = run_script("train_zoo", *common, *flags, "--init-policies", str(start), str(keeper), "--run-dir", str(run))
    assert p.returncode == 0, p.stderr[-2000:]
    kicker, meta = envs.policy.load_policy(str(run / "policy_agent0.pt"))
    ego = kd.ego_heading["ego"] | {"toward": kd.target_offset, "within": 0.35, "yaw": 0.47}
    assert kicker.heading == kd.ego_heading | {"ego": ego, "target": kd.target} == meta["heading"]
    assert envs.policy.load_policy(str(run / "policy_agent1.pt"))[0].heading == kd.ego_heading
    obs = seat_obs("KickAndDefend-v0", 0)
    np.testing.assert_allclose(envs.policy.NumpyActor(kicker)(obs), kicker.act(obs), rtol=1e-4, atol=1e-4)
    assert_refused_in_one_line(
        common,
        ["--ego-frame", "--bearing-frame", "0.35"],
        "error: --bearing-frame points the kicker's frame",
        tmp_path / "bad",
    )


def test_anchor_weight_holds_a_learner_near_its_start_policy_kept_in_its_state(tmp_path):
    """--anchor-weight: the start policies are kept in state.pt as they started, and a large weight
    keeps each learner's mean action far nearer its start policy's than the same run without it;
    the weight may change on --resume; a learner without a start policy (fresh, or a state that
    kept none) is refused in one line before anything is written."""
    _, keeper, common = kd_start_policies(tmp_path)
    start = tmp_path / "trained.pt"  # statistics of many samples: they hardly move in this run, the weights do
    seat = {"env_id": "KickAndDefend-v0", "seat": "agent0", "action_bound": 0.4}
    save_policy(str(start), random_policy(384, 17), **seat, training={"global_step": 10**9})
    common = [*common, "--learning-rate", "0.003", "--total-timesteps", "2048", "--init-policies", str(start), str(keeper)]
    obs = seat_obs("KickAndDefend-v0", 0)
    base = envs.policy.load_policy(str(start))[0].act(obs)
    moved = {}
    for weight in ("0", "100"):
        run = tmp_path / f"w{weight}"
        p = run_script("train_zoo", *common, "--anchor-weight", weight, "--run-dir", str(run))
        assert p.returncode == 0, p.stderr[-2000:]
        moved[weight] = np.abs(envs.policy.load_policy(str(run / "policy_agent0.pt"))[0].act(obs) - base).mean()
    assert moved["100"] < 0.2 * moved["0"], moved
    state = torch.load(tmp_path / "w100" / "state.pt", weights_only=True)
    start_sd = envs.policy.load_policy(str(start))[0].state_dict()
    for k, v in state["anchors"]["0"]["actor_mean"].items():
        torch.testing.assert_close(v, start_sd[f"actor_mean.{k}"])
    p = run_script("train_zoo", "--resume", str(tmp_path / "w0" / "state.pt"), "--total-timesteps", "2176")
    assert p.returncode == 0, p.stderr[-2000:]  # no weight, no anchor needed
    p = run_script(
        "train_zoo", "--resume", str(tmp_path / "w100" / "state.pt"), "--total-timesteps", "2176", "--anchor-weight", "1"
    )
    assert p.returncode == 0, p.stderr[-2000:]
    _, _, fresh = kd_start_policies(tmp_path)
    assert_refused_in_one_line(
        fresh,
        ["--anchor-weight", "1"],
        "error: --anchor-weight pulls each learner toward its start policy: role 0",
        tmp_path / "bad",
    )


def test_resume_into_another_folder_goes_on_from_a_copy_and_leaves_the_source(tmp_path):
    """--resume SRC --run-dir NEW: a new phase in NEW from a copy of SRC's state (SRC's bytes unchanged,
    NEW's state goes on from SRC's step); NEW holding a different state.pt is refused in one line."""
    _, _, common = kd_start_policies(tmp_path)
    src, new = tmp_path / "src", tmp_path / "new"
    p = run_script("train_zoo", *common, "--run-dir", str(src))
    assert p.returncode == 0, p.stderr[-2000:]
    before = (src / "state.pt").read_bytes()
    p = run_script("train_zoo", "--resume", str(src / "state.pt"), "--run-dir", str(new), "--total-timesteps", "256")
    assert p.returncode == 0, p.stderr[-2000:]
    assert (src / "state.pt").read_bytes() == before
    s0 = torch.load(src / "state.pt", weights_only=False)
    s1 = torch.load(new / "state.pt", weights_only=False)
    assert s1["global_step"] == 2 * s0["global_step"] and (new / "policy_agent0.pt").exists()
    went_on = (new / "state.pt").read_bytes()
    p = run_script("train_zoo", "--resume", str(src / "state.pt"), "--run-dir", str(new), "--total-timesteps", "384")
    err = (p.stdout + p.stderr).strip()
    assert (
        p.returncode != 0 and err.startswith(f"error: --run-dir {new} holds another state.pt") and len(err.splitlines()) == 1
    )
    assert (new / "state.pt").read_bytes() == went_on and (src / "state.pt").read_bytes() == before
