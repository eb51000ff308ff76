"""Packaging and the gymnasium side (docs/arenas.md, "Using the arenas from gymnasium and PettingZoo"):
the wheel's dependencies and data, runtime imports all declared, `advmujoco/` registration,
`check_env` through a spec, vector `final_info` as gymnasium's SyncVectorEnv writes it, and
`render_fps` = 1 / step duration."""

from __future__ import annotations

import ast
import glob
import importlib.metadata
import json
import os
import re
import shutil
import subprocess
import sys
import tomllib
import warnings
import zipfile

import gymnasium
import numpy as np
import pytest
from packaging.requirements import Requirement

import envs
from envs.registration import NAMESPACE, register_envs

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PYPROJECT = tomllib.load(open(os.path.join(ROOT, "pyproject.toml"), "rb"))["project"]


def _norm(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


RUNTIME = {_norm(Requirement(r).name): Requirement(r) for r in PYPROJECT["dependencies"]}
EXTRAS = {
    _norm(Requirement(r).name): Requirement(r)
    for rs in PYPROJECT["optional-dependencies"].values()
    for r in rs
    if _norm(Requirement(r).name) != _norm(PYPROJECT["name"])
}


# ---------------------------------------------------------------- packaging
def test_wheel_declares_pettingzoo_and_ships_zoo_and_py_typed(tmp_path):
    src = tmp_path / "src"  # a copy, so that setuptools' build/ and egg-info stay out of the work tree
    shutil.copytree(os.path.join(ROOT, "envs"), src / "envs", ignore=shutil.ignore_patterns("__pycache__"))
    for f in ("pyproject.toml", "LICENSE"):
        shutil.copy(os.path.join(ROOT, f), src / f)
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--quiet",
            "--no-deps",
            "--no-build-isolation",
            "-w",
            str(tmp_path / "dist"),
            str(src),
        ],
        check=True,
    )
    (wheel,) = glob.glob(str(tmp_path / "dist" / "*.whl"))
    with zipfile.ZipFile(wheel) as z:
        names = set(z.namelist())
        (meta,) = [n for n in names if n.endswith(".dist-info/METADATA")]
        requires = [
            Requirement(line.split(":", 1)[1].strip())
            for line in z.read(meta).decode().splitlines()
            if line.startswith("Requires-Dist:")
        ]
    unconditional = {_norm(r.name) for r in requires if r.marker is None}
    assert {"pettingzoo", "torch", "mujoco", "gymnasium", "numpy"} <= unconditional
    assert "envs/py.typed" in names
    shipped = {
        os.path.relpath(f, ROOT)
        for ext in ("pt", "json")
        for f in glob.glob(os.path.join(ROOT, "envs", "zoo", "*", "*." + ext))
    }
    assert any(f.endswith(".pt") for f in shipped)
    assert shipped <= names, f"zoo files missing from the wheel: {sorted(shipped - names)}"

    # installed from the wheel (into a folder of its own; the dependencies are this interpreter's) and used
    # from another directory: the package, not the checkout, answers, zoo victims and registration included
    target = tmp_path / "site"
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--target", str(target), wheel], check=True
    )
    code = (
        "import envs, gymnasium, numpy as np; print(envs.__file__); envs.make('SumoAnts-v0').reset(seed=0); "
        "v = envs.make_vec('RunToGoalAnts-v0', 2, opponent='zoo:1', seed=0); v.reset(seed=0); "
        "v.step(np.zeros(v.action_space.shape, dtype=np.float32)); "
        "gymnasium.make('advmujoco/SumoAnts-v0', opponent='zoo:1').reset(seed=0); print('ok')"
    )
    env = {**os.environ, "PYTHONPATH": str(target)}
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    where, ok = out.stdout.split()[-2:]
    assert ok == "ok" and where.startswith(str(target)), out.stdout


def _distributions(modules) -> set[str]:
    """Distributions that provide the given top-level modules (stdlib and `envs` left out)."""
    dists = importlib.metadata.packages_distributions()
    out = set()
    for m in set(modules) - set(sys.stdlib_module_names) - {"envs"}:
        assert m in dists, f"no installed distribution provides module {m!r}"
        out.add(frozenset(_norm(d) for d in dists[m]))
    return out


def _imports_in_envs() -> set[str]:
    """Top-level names of the absolute imports anywhere in envs/ (at any depth of the code)."""
    names = set()
    for path in glob.glob(os.path.join(ROOT, "envs", "**", "*.py"), recursive=True):
        for node in ast.walk(ast.parse(open(path).read())):
            if isinstance(node, ast.Import):
                names |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module != "__future__":
                names.add(node.module.split(".")[0])
    return names


def test_runtime_imports_are_declared_dependencies():
    code = (
        "import sys, json, envs; envs.make('SumoAnts-v0'); envs.make_vec('SumoAnts-v0', 2, opponent='zoo:1');"
        " envs.make_single('SumoAnts-v0', opponent='zoo:1');"
        " print(json.dumps(sorted({m.split('.')[0] for m in sys.modules})))"
    )
    loaded = json.loads(
        subprocess.run([sys.executable, "-c", code], cwd=ROOT, check=True, capture_output=True, text=True).stdout.splitlines()[
            -1
        ]
    )
    # What envs' own code imported (not what its dependencies import in turn).
    used = set(loaded) & _imports_in_envs()
    assert {"pettingzoo", "torch", "mujoco", "gymnasium", "numpy"} <= used
    for provider in _distributions(used):
        assert provider & set(RUNTIME), f"{sorted(provider)} is imported by envs but not in [project].dependencies"
    # Imports outside those paths (envs.evaluate's tyro, its --video imageio) need a runtime dep or an extra.
    for provider in _distributions(_imports_in_envs()):
        assert provider & (set(RUNTIME) | set(EXTRAS)), f"{sorted(provider)} is imported in envs/ but not declared"


def test_pins_satisfy_pyproject_ranges():
    pins = {}
    for f in ("requirements.txt", "requirements-test.txt"):
        for line in open(os.path.join(ROOT, f)):
            line = line.split("#")[0].strip()
            if line and not line.startswith("-r"):
                r = Requirement(line)
                pins[_norm(r.name)] = next(iter(r.specifier)).version
    assert set(RUNTIME) <= set(pins), "every runtime dependency is pinned in requirements.txt"
    for name, version in pins.items():
        req = RUNTIME.get(name) or EXTRAS.get(name)
        assert req is not None, f"{name} is pinned but not in pyproject.toml"
        assert req.specifier.contains(version), f"{name}=={version} is outside pyproject's {req}"


# ---------------------------------------------------------------- gymnasium registration
def test_every_game_registered_idempotently():
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # gymnasium warns when a registration is overridden
        register_envs(envs.ENV_IDS)
    for env_id in envs.ENV_IDS:
        spec = gymnasium.spec(f"{NAMESPACE}/{env_id}")
        assert spec.kwargs == {"env_id": env_id} and spec.max_episode_steps is None


def test_gymnasium_make_and_make_vec():
    from envs.opponents import PolicyOpponent
    from envs.vector import ArenaEnv, ArenaVectorEnv

    env = gymnasium.make("advmujoco/SumoAnts-v0", opponent="zoo:1")
    assert type(env.unwrapped) is ArenaEnv and isinstance(env.unwrapped.vec.opponent, PolicyOpponent)
    chain, e = [], env
    while e is not e.unwrapped:
        chain.append(type(e).__name__)
        e = e.env
    assert "TimeLimit" not in chain  # the games end themselves at 500 steps
    env.reset(seed=0)
    env.step(env.action_space.sample())
    vec = gymnasium.make_vec("advmujoco/SumoAnts-v0", num_envs=8, vectorization_mode="vector_entry_point", opponent="zoo:1")
    assert type(vec) is ArenaVectorEnv and vec.num_envs == 8 and isinstance(vec.opponent, PolicyOpponent)
    obs, _ = vec.reset(seed=0)
    assert obs.shape == (8, 137)


@pytest.mark.parametrize("render_mode", [None, "rgb_array"])
def test_check_env_with_spec(render_mode):
    from gymnasium.utils.env_checker import check_env

    env = gymnasium.make("advmujoco/RunToGoalAnts-v0", render_mode=render_mode)
    assert env.unwrapped.spec is not None
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a checker warning is a failure, except (pytest.ini) the unbounded Box
        warnings.filterwarnings("ignore", message=".*Box observation space")
        check_env(env.unwrapped)  # with a spec, this also renders a fresh env in each render mode
    env.close()


# ---------------------------------------------------------------- vector infos
def _episode_ends(env, actions, seed):
    """(arena, length, outcome, return) of every episode end, read from info["final_info"]."""
    env.reset(seed=seed)
    ends, last = [], None
    for a in actions:
        *_, info = env.step(a)
        if "final_info" in info:
            fin, last = info["final_info"], info
            for i in np.flatnonzero(info["_final_info"]):
                assert fin["_episode"][i] and fin["_outcome"][i] and fin["episode"]["_l"][i]
                ep = fin["episode"]
                ends.append((int(i), int(ep["l"][i]), int(fin["outcome"][i]), float(ep["r"][i])))
    return ends, last


def test_final_info_as_sync_vector_env():
    from gymnasium.vector import AutoresetMode
    from gymnasium.wrappers import RecordEpisodeStatistics

    gym_id, seed = "advmujoco/SumoAnts-v0", 16  # arena 0 loses at step 95 (random actions), arena 1 ties at 500
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (500, 2, 8)).astype(np.float32)
    ours = gymnasium.make_vec(gym_id, num_envs=2, vectorization_mode="vector_entry_point", opponent="zero")
    sync = gymnasium.make_vec(
        gym_id,
        num_envs=2,
        vectorization_mode="sync",
        opponent="zero",
        vector_kwargs={"autoreset_mode": AutoresetMode.SAME_STEP},
        wrappers=[RecordEpisodeStatistics],
    )
    a, a_info = _episode_ends(ours, actions, seed)
    b, b_info = _episode_ends(sync, actions, seed)
    assert [e[:3] for e in a] == [e[:3] for e in b]
    np.testing.assert_allclose([e[3] for e in a], [e[3] for e in b], rtol=1e-9)
    assert {e[2] for e in a} == {-1, 0}  # a loss and a tie
    # The same layout: top-level masks, and final_info's keys a subset of SyncVectorEnv's (which
    # also repeats every per-step key), with the same nested episode dict.
    assert a_info["_final_info"].dtype == b_info["_final_info"].dtype == bool
    assert set(a_info["final_info"]) <= set(b_info["final_info"])
    episode_keys = {"r", "l", "t", "_r", "_l", "_t"}
    assert set(a_info["final_info"]["episode"]) == set(b_info["final_info"]["episode"]) == episode_keys
    for k in ("outcome", "_outcome", "_episode"):
        assert a_info["final_info"][k].dtype.kind == b_info["final_info"][k].dtype.kind
    # The top-level keys that the attack scripts read stay.
    assert {"episode", "_episode", "outcome", "_outcome", "final_obs", "_final_obs"} <= set(a_info)


# ---------------------------------------------------------------- render_fps
@pytest.mark.parametrize("env_id", envs.ENV_IDS)
def test_render_fps_is_real_time(env_id):
    physics = envs.game_class(env_id).physics
    fps = 1.0 / (physics.timestep * physics.frame_skip)
    single, parallel = envs.make_single(env_id), envs.make(env_id)
    for view in (single, single.vec, parallel):
        assert view.metadata["render_fps"] == pytest.approx(fps)
    assert envs.make_vec(env_id, 1).metadata["render_fps"] == pytest.approx(fps)
    assert "render_fps" not in type(single).metadata  # per game, not per class


@pytest.mark.parametrize(
    "script", ["ppo_valuediff.py", "ppo_rnd_raw.py", "ppo_rnd_victim_aware.py", "adv_retrain.py", "train_zoo.py"]
)
def test_env_id_help_lists_every_game(script):
    """`--help` of every training script names the valid ids (its Args docstring of --env-id)."""
    import envs

    lines = open(os.path.join(ROOT, script)).read().splitlines()
    doc = lines[next(i for i, ln in enumerate(lines) if ln.strip().startswith("env_id: str")) + 1]
    assert doc.strip() == f'"""the id of the game: {", ".join(envs.ENV_IDS)}"""'
