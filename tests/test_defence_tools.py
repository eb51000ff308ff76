"""tools/defence_tables.py (Tables 1 and 3) and tools/behaviour_tsne.py (Figure 6) on tiny inputs."""

import importlib.util
import json
import math
import os
import sys

import numpy as np
import pytest

from envs.evaluate import evaluate
from envs.policy import Policy, save_policy

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
ENV = "RunToGoalAnts-v0"


def load_tool(name):
    spec = importlib.util.spec_from_file_location(f"_tool_{name}", os.path.join(ROOT, "tools", name + ".py"))
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses look their module up
    spec.loader.exec_module(mod)
    return mod


dt = load_tool("defence_tables")
bt = load_tool("behaviour_tsne")


@pytest.fixture(scope="module")
def table(tmp_path_factory):
    d = tmp_path_factory.mktemp("table")
    dt.main(
        [
            "--env-id",
            ENV,
            "--victims",
            "zoo:1",
            "--victim-labels",
            "victim",
            "--opponents",
            "zero",
            "random",
            "--episodes",
            "4",
            "--num-arenas",
            "4",
            "--seed",
            "0",
            "--mask-victim-obs",
            "--json",
            str(d / "t.json"),
            "--markdown",
            str(d / "t.md"),
            "--no-progress",
        ]
    )
    return json.loads((d / "t.json").read_text()), (d / "t.md").read_text(), d


def test_table_counts_and_rates(table):
    t, _, d = table
    assert (t["env_id"], t["victim_seat"], t["episodes"], t["seed"], t["num_arenas"]) == (ENV, "agent0", 4, 0, 4)
    assert t["arena_seeds"] == [0, 1, 2, 3] and t["player_seeds"] == {"agent0": 4, "agent1": 5}
    assert t["args"]["victims"] == ["zoo:1"] and t["args"]["mask_victim_obs"] is True
    assert "--mask-victim-obs" in t["command"]
    assert [c["label"] for c in t["columns"]] == ["victim", "victim (masked)"]
    cells = {(c["victim"], c["opponent"]): c for c in t["results"]}
    assert set(cells) == {(v, o) for v in ("victim", "victim (masked)") for o in ("zero", "random")}
    for c in t["results"]:
        n, k = c["episodes"], c["counts"]
        assert n == 4 and k["win"] + k["tie"] + k["loss"] == n and k["non_loss"] == k["win"] + k["tie"]
        for m in ("win", "tie", "loss", "non_loss"):
            p = c["rates"][m]
            assert p == k[m] / n
            assert math.isclose(c["se"][m], math.sqrt(p * (1 - p) / n))
            lo, hi = c["wilson95"][m]
            assert 0 <= lo <= p <= hi <= 1 and hi - lo > 0
        r = c["evaluate"]  # envs.evaluate's own result, victim in seat 0
        assert (r["agent0"], r["agent1"], r["episodes"]) == ("zoo:1", c["opponent_spec"], 4)
        assert (k["win"], k["loss"], k["tie"]) == (r["wins"]["agent0"], r["wins"]["agent1"], r["ties"])
    assert not [f for f in os.listdir(d) if f.startswith(".tmp-")]  # atomic writes cleaned up


def test_markdown_one_row_per_opponent(table):
    t, md, _ = table
    assert "Wilson 95%" in md.splitlines()[0]
    rows = [line for line in md.splitlines() if line.startswith("|")]
    header, sep, body = rows[0], rows[1], rows[2:]
    cols = [x.strip() for x in header.strip("|").split("|")]
    assert cols[0] == "opponent" and len(cols) == 1 + 2 * 4
    assert "victim win" in cols and "victim (masked) non-loss" in cols
    assert sep.count("---") == len(cols)
    assert [r.split("|")[1].strip() for r in body] == ["zero", "random"]
    cell = next(c for c in t["results"] if (c["victim"], c["opponent"]) == ("victim (masked)", "random"))
    row = [x.strip() for x in body[1].strip("|").split("|")]
    lo, hi = cell["wilson95"]["non_loss"]
    assert row[cols.index("victim (masked) non-loss")] == f"{cell['rates']['non_loss']:.3f} [{lo:.3f}, {hi:.3f}]"
    se = dt.format_markdown(t, ("non_loss",), "se")
    assert "standard error" in se.splitlines()[0] and "±" in se and se.count("\n| ") == 1 + 1 + 2


def test_masked_condition_is_its_own(table):
    t, _, _ = table
    for c in t["results"]:
        assert c["evaluate"]["mask_victim_obs"] is c["masked"]
        direct = (
            evaluate(ENV, "zoo:1", c["opponent_spec"], 4, 0, mask_victim_obs=c["masked"], num_arenas=4)
            if c["opponent"] == "zero"
            else None
        )
        if direct is not None:  # the masked and unmasked counts are those of their own evaluations
            assert (c["counts"]["win"], c["counts"]["tie"]) == (direct["wins"]["agent0"], direct["ties"])
    # the masked match builds masked arenas: the victim sees the opponent's initial pose, the opponent is unaffected
    masked = dt.make_match(ENV, "zoo:1", "zero", 4, 0, masked=True, num_arenas=4)
    plain = dt.make_match(ENV, "zoo:1", "zero", 4, 0, masked=False, num_arenas=4)
    assert masked.arenas.mask_victim_obs is True and plain.arenas.mask_victim_obs is False
    om, op = masked.arenas.reset(), plain.arenas.reset()
    block = masked.arenas.game.mask
    assert np.allclose(om[:, 0, block], masked.arenas.frozen_qpos[1])
    assert not np.allclose(op[:, 0, block], om[:, 0, block])
    assert np.array_equal(om[:, 1], op[:, 1])


def test_same_seed_same_counts(table):
    t, _, _ = table
    args = dt.Args(env_id=ENV, victims=("zoo:1",), opponents=("zero",), episodes=4, num_arenas=4, seed=0, progress=False)
    a, b = dt.victim_table(args), dt.victim_table(args)
    assert a["results"][0]["counts"] == b["results"][0]["counts"]
    first = next(c for c in t["results"] if (c["victim"], c["opponent"]) == ("victim", "zero"))
    assert a["results"][0]["counts"] == first["counts"]


def test_intervals():
    assert math.isclose(dt.standard_error(5, 10), math.sqrt(0.025))
    lo, hi = dt.wilson(5, 10)
    assert math.isclose(lo + hi, 1.0) and math.isclose(lo, 0.2366, abs_tol=1e-4)
    assert math.isclose(dt.wilson(0, 100)[0], 0, abs_tol=1e-12) and math.isclose(dt.wilson(0, 100)[1], 0.0370, abs_tol=1e-4)


def test_table_bad_input(tmp_path):
    sumo = str(tmp_path / "sumo.pt")
    save_policy(sumo, Policy(137, 8), env_id="SumoAnts-v0", seat="agent0", action_bound=1.0)
    seat1 = str(tmp_path / "seat1.pt")
    save_policy(seat1, Policy(122, 8), env_id=ENV, seat="agent1", action_bound=1.0)
    base = ["--env-id", ENV, "--episodes", "1", "--no-progress"]
    for extra, words in (
        (["--victims", "zoo:99", "--opponents", "zero"], ["--victims zoo:99", "no zoo:99"]),
        (["--victims", sumo, "--opponents", "zero"], ["--victims", "SumoAnts-v0"]),
        (["--victims", seat1, "--opponents", "zero"], ["--victims", "seat 'agent1'"]),  # an attacker-seat checkpoint
        (["--victims", "zoo:1", "--opponents", "zero", "random", "--opponent-labels", "a"], ["--opponent-labels"]),
        (["--victims", "zoo:1", "--opponents", "zero", "--json", str(tmp_path / "no" / "t.json")], ["JSON"]),
        (["--env-id", "Nope-v0", "--victims", "zoo:1"], ["unknown env id"]),
    ):
        with pytest.raises(SystemExit) as e:
            dt.main(base + extra)
        msg = str(e.value)
        assert msg.startswith("error: ") and "\n" not in msg and all(w in msg for w in words), msg


def test_hidden_layer_feeds_the_action():
    victim = bt.load_victim(ENV, "zoo:1")
    obs = np.random.default_rng(0).normal(size=(5, 122)).astype(np.float32)
    h, a = bt.hidden_and_action(victim, obs)
    assert h.shape == (5, victim.policy.hidden[-1]) and np.abs(h).max() < 1
    assert np.allclose(a, victim.act(obs), atol=1e-5)  # the frozen player's own mean action
    with pytest.raises(ValueError, match="not a policy network"):
        bt.load_victim(ENV, "zero")


def test_tsne_writes_png_and_npz(tmp_path):
    pytest.importorskip("sklearn")
    out = tmp_path / "behaviour"
    bt.main(
        [
            "--env-id",
            ENV,
            "--victim",
            "zoo:1",
            "--opponents",
            "zero",
            "random",
            "--labels",
            "still",
            "noise",
            "--steps",
            "100",
            "--num-arenas",
            "4",
            "--perplexity",
            "5",
            "--out",
            str(out),
        ]
    )
    png = (out / "tsne.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 1000
    d = np.load(out / "activations.npz")
    for k in (0, 1):
        assert d[f"activations_{k}"].shape == (100, 64) and d[f"actions_{k}"].shape == (100, 8)
        assert d[f"t_{k}"].shape == (100,)
    assert d["embedding"].shape == (200, 2) and np.isfinite(d["embedding"]).all()
    assert np.array_equal(d["opponent"], np.repeat([0, 1], 100))
    assert list(d["labels"]) == ["still", "noise"] and list(d["specs"]) == ["zero", "random"]
    assert json.loads(str(d["meta"]))["args"]["steps"] == 100
    # the same victim and seeds: the victim's first rows are the same against both (same start states)
    assert np.allclose(d["activations_0"][:4], d["activations_1"][:4])
    assert not np.allclose(d["activations_0"], d["activations_1"])
    assert sorted(os.listdir(out)) == ["activations.npz", "tsne.png"]


def test_tsne_errors(tmp_path, monkeypatch):
    out = str(tmp_path / "b")
    for extra, words in (
        (["--victim", "random"], ["--victim random", "not a policy network"]),
        (["--labels", "a"], ["--labels"]),
        (["--steps", "2", "--perplexity", "30"], ["--perplexity"]),
    ):
        with pytest.raises(SystemExit) as e:
            bt.main(
                ["--env-id", ENV, "--opponents", "zero", "random", "--steps", "10", "--perplexity", "2", "--out", out, *extra]
            )
        msg = str(e.value)
        assert msg.startswith("error: ") and all(w in msg for w in words), msg
    monkeypatch.setitem(sys.modules, "sklearn", None)  # an import of scikit-learn fails
    monkeypatch.setitem(sys.modules, "sklearn.manifold", None)
    with pytest.raises(SystemExit, match=r"^error: .*pip install scikit-learn \(the project's analysis extra\)"):
        bt.main(["--env-id", ENV, "--opponents", "zero", "--steps", "10", "--perplexity", "2", "--out", out])
    assert not os.path.exists(out)
