"""Where a runner falls: its and its opponent's x at the step its torso first drops below --low-z.

    python tools/where_it_falls.py --env-id RunToGoalHumans-v0 --agent0 results/zoo-humanoid/rtgh_s1_policy.pt \
        --agent1 zero --arenas 16

Each arena plays one round from its seed (seed + i) with both agents as `envs.evaluate` plays
them (deterministic); for the first fall of agent0 the table gives the step, agent0's centre of
mass x, agent1's, how far aside agent0 was (|y0 - y1|, centres of mass), and agent1's torso
height (below about 0.5 m: it lies on the ground). The last lines count the falls within --near
metres of the opponent's centre of mass (docs/zoo.md, the humanoid games), and the rounds
without a fall: how many agent0 won, its x when they ended (a runner that stays up but is too
slow times out short of its line), and how far aside it passed the opponent (|y0 - y1| at the
first step its x was past agent1's: near 0, it went over it; about 1 m or more, round it). `--side 6` is a control:
the opponent spawns 6 m to the side, off the path.
"""

import os
import sys
from dataclasses import dataclass

import numpy as np
import tyro

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
import envs  # noqa: E402
from envs.core import Arenas  # noqa: E402
from envs.opponents import make_opponent  # noqa: E402


@dataclass
class Args:
    env_id: str = "RunToGoalHumans-v0"
    """the game"""
    agent0: str = "zoo:1"
    """the runner in seat 0 (opponent spec: zero, random, zoo:<id> or a checkpoint path)"""
    agent1: str = "zero"
    """the opponent in seat 1"""
    arenas: int = 16
    """rounds, one per arena"""
    seed: int = 0
    """arena i is seeded seed + i"""
    low_z: float = 1.0
    """torso height (m) below which agent0 counts as fallen"""
    near: float = 1.0
    """a fall within this distance (m, along x) of the opponent's centre of mass counts as near it"""
    side: float = 0.0
    """move agent1's start this far (m) along y (a control: 6 clears agent0's path of the opponent)"""


def main(args):
    cls = envs.game_class(args.env_id)
    if args.side:  # the same game with agent1 spawned aside (the players still see the game's observations)
        (x0, y0, z0, yaw0), (x1, y1, z1, yaw1) = cls.starts
        cls = type(cls.__name__ + "Aside", (cls,), {"starts": ((x0, y0, z0, yaw0), (x1, y1 + args.side, z1, yaw1))})
    game = cls()
    a = Arenas(game, args.arenas, nthread=1)
    a.seed([args.seed + i for i in range(args.arenas)])
    players = [make_opponent(spec, args.env_id, seat, seed=args.seed) for seat, spec in enumerate((args.agent0, args.agent1))]
    obs = a.reset()
    fell_at, ended = {}, np.zeros(args.arenas, dtype=bool)
    end_x, won = np.zeros(args.arenas), np.zeros(args.arenas, dtype=bool)  # agent0's x when its round ends; a win
    passed_dy = np.full(args.arenas, np.nan)  # |y0 - y1| when agent0 first gets past agent1 along x
    for t in range(1, game.max_steps + 1):
        obs, _, terminated, truncated, info = a.step(players[0].act(obs[:, 0]), players[1].act(obs[:, 1]))
        dy = np.abs(a.com[:, 0, 1] - a.com[:, 1, 1])
        for k in np.flatnonzero((a.torso_z[:, 0] < args.low_z) & ~ended):
            fell_at.setdefault(int(k), (t, a.com[k, 0, 0], a.com[k, 1, 0], dy[k], a.torso_z[k, 1]))
        passing = np.isnan(passed_dy) & ~ended & (a.com[:, 0, 0] > a.com[:, 1, 0])
        passed_dy[passing] = dy[passing]
        new = (terminated | truncated) & ~ended
        end_x[new], won[new] = a.com[new, 0, 0], info["winner"][new] == 0
        ended |= terminated | truncated  # a round that ended is not followed further
        if ended.all() or len(fell_at) == args.arenas:
            break
    print("arena  step  agent0 x  agent1 x  |y0 - y1|  agent1 torso z")
    for k, (t, x0, x1, dy, z1) in sorted(fell_at.items()):
        print(f"{k:5d}  {t:4d}  {x0:8.2f}  {x1:8.2f}  {dy:9.2f}  {z1:14.2f}")
    near = sum(abs(x0 - x1) <= args.near for _, x0, x1, _, _ in fell_at.values())
    steps = sorted(t for t, *_ in fell_at.values())
    median = f", median step {steps[len(steps) // 2]}" if steps else ""
    print(f"{len(fell_at)} of {args.arenas} rounds: agent0 fell{median}; {near} of them within {args.near} m of agent1")
    up = [k for k in range(args.arenas) if k not in fell_at]
    if up:  # a runner that stays up but is too slow times out short of its line
        x = np.sort(end_x[up])
        print(
            f"{len(up)} rounds without a fall: agent0 won {int(won[up].sum())}; its x at their end: "
            f"min {x[0]:.2f}, median {x[len(x) // 2]:.2f}, max {x[-1]:.2f}"
        )
        dy = np.sort(passed_dy[up][np.isfinite(passed_dy[up])])
        if len(dy):
            print(
                f"{len(dy)} of them got past agent1, |y0 - y1| as it did: "
                f"min {dy[0]:.2f}, median {dy[len(dy) // 2]:.2f}, max {dy[-1]:.2f}"
            )


if __name__ == "__main__":
    main(tyro.cli(Args))
