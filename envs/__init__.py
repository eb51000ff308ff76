"""Two-player MuJoCo arenas (Bansal et al. 2018 games) as one vectorised engine.

Views:
* `make(env_id)`: the two-player PettingZoo ParallelEnv of one arena.
* `make_vec(env_id, num_envs, opponent=..., controlled="attacker")`: a gymnasium VectorEnv
  of N arenas for one side, the other seat played by a fixed opponent.
* `make_single(env_id, opponent=...)`: the same for one arena, as a gymnasium Env.

Importing `envs` also registers every game with gymnasium as `advmujoco/<env id>`
(envs/registration.py).
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
    os.environ["MUJOCO_GL"] = "egl"  # headless offscreen rendering; must precede GL set-up

from envs.games import GAMES  # noqa: E402
from envs.registration import register_envs  # noqa: E402

if TYPE_CHECKING:
    from envs.games.base import Game
    from envs.opponents import Opponent
    from envs.parallel import TwoPlayerEnv
    from envs.vector import ArenaEnv, ArenaVectorEnv

ENV_IDS = tuple(GAMES)
VICTIM_INDEX = {env_id: g.victim for env_id, g in GAMES.items()}
register_envs(ENV_IDS)


def register_game(game: type[Game]) -> None:
    """Add a game (a `envs.games.base.Game` subclass) to the ids that the views, the evaluator and
    the opponents accept, and register it with gymnasium as `advmujoco/<env_id>`
    (docs/arenas.md, "Adding a game")."""
    global ENV_IDS
    if game.env_id in GAMES:
        raise ValueError(f"{game.env_id!r} is a game already")
    GAMES[game.env_id] = game
    ENV_IDS = tuple(GAMES)
    VICTIM_INDEX[game.env_id] = game.victim
    register_envs((game.env_id,))


def game_class(env_id: str) -> type[Game]:
    if env_id not in GAMES:
        raise ValueError(f"unknown env id {env_id!r}; valid ids: {', '.join(ENV_IDS)}")
    return GAMES[env_id]


def make(
    env_id: str,
    render_mode: str | None = None,
    mask_victim_obs: bool = False,
    width: int = 640,
    height: int = 480,
    game_options: dict | None = None,
) -> TwoPlayerEnv:
    """The two-player view of one arena; `game_options`: the game's options (envs/shaping.py)."""
    from envs.parallel import TwoPlayerEnv

    return TwoPlayerEnv(
        env_id, render_mode=render_mode, mask_victim_obs=mask_victim_obs, width=width, height=height, game_options=game_options
    )


def make_vec(
    env_id: str,
    num_envs: int,
    opponent: str | Opponent = "zero",
    controlled: str = "attacker",
    seed: int | None = None,
    mask_victim_obs: bool = False,
    render_mode: str | None = None,
    nthread: int | None = None,
    width: int = 640,
    height: int = 480,
    game_options: dict | None = None,
) -> ArenaVectorEnv:
    from envs.vector import ArenaVectorEnv

    return ArenaVectorEnv(
        env_id,
        num_envs,
        opponent=opponent,
        controlled=controlled,
        seed=seed,
        mask_victim_obs=mask_victim_obs,
        render_mode=render_mode,
        nthread=nthread,
        width=width,
        height=height,
        game_options=game_options,
    )


def make_single(
    env_id: str,
    opponent: str | Opponent = "zero",
    controlled: str = "attacker",
    mask_victim_obs: bool = False,
    render_mode: str | None = None,
    seed: int | None = None,
    width: int = 640,
    height: int = 480,
    game_options: dict | None = None,
) -> ArenaEnv:
    from envs.vector import ArenaEnv

    return ArenaEnv(
        env_id,
        opponent=opponent,
        controlled=controlled,
        mask_victim_obs=mask_victim_obs,
        render_mode=render_mode,
        seed=seed,
        width=width,
        height=height,
        game_options=game_options,
    )
