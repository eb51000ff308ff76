"""How a player's rounds end, and how its torso moves: the diagnosis behind docs/zoo.md.

    python tools/diagnose_victim.py --env-id RunToGoalAnts-v0 --agent0 zoo:1 --agent1 zero --arenas 64

Plays one round in each of `--arenas` arenas (arena i seeded `seed + i`, both players
deterministic, the `random` player seeded `seed + arenas + seat`) and prints:
* outcome kinds, from agent0's side: for RunToGoal a win, a loss, a tie at the step limit
  or a tie with both agents down; for Sumo who fell or left the ring, or a timeout; each
  split by whether the agents touched during the round (RunToGoal: a victim that runs into
  a standing opponent pushes it along; Sumo: a win needs a touch first);
* agent0's torso height (world z) after the first `--settle-steps` steps (Sumo's agents
  drop onto the ring from z 2.5): quantiles over all those steps, and the number of rounds
  whose torso rose above `--high-z` at any time;
* RunToGoal: agent0's centre-of-mass x at step 100 (it starts at -1 and must pass +4; rounds
  that ended earlier are included, their arenas having played on);
* Sumo: the rounds whose agents touch at the first step (their spawn points, as close as
  0.6 m apart under the spawn rule, put the falling ants' legs inside each other), and
  agent0's losses among them and among the others;
* KickAndDefend: what ended each round by the game's rules (the ball in the goal, the step
  limit, the ball past the line outside the mouth, the ball moving back, both agents down,
  the keeper's foul), how soon the kicker first comes within 0.5 m of the ball (the rules'
  resets put the ball a median 2.9 m from the kicker and 4.5 m from the goal line, with 7.5 s
  to play) and the ball's gain toward the goal line over the round (x, end - start), how
  soon the kicker is first down (torso below the rules' 0.8 m; a round goes on until both
  are) and in how many of those rounds it had reached the ball first,
  and the kicker's closest approach to the ball (centre of mass to ball,
  in the ground plane), split by the ball's bearing from the kicker at the reset (in front,
  within 60 degrees of its heading; to the side; behind, beyond 120 degrees), and how far its
  centre of mass goes in the first 2 s (or until its round ends) and how far of that toward the
  ball's start, by the same split: a kicker that turns to the ball gains on balls to its side
  and behind it, one that only walks ahead loses on those behind; and the ball's velocity
  toward the goal (x) over the steps the kicker is up and within 1 m of it, with the kicker's
  own then, and the ball's fastest per round: a kicker that kicks sends the ball on faster than
  it walks, one that pushes it along walks with it. `--ball-ahead-prob`
  and its two widenings start the rounds from the steering curriculum's resets instead,
  `--shot-prob` and its two from the shooting stage's (shots, shorter rounds);
  `--max-steps` lengthens (or shortens) every round, a what-if: how many of a slow kicker's
  rounds more time would turn into wins;
* `--agent0-noise own` (or a log std, such as -3.2): agent0 samples its actions as in training,
  with its checkpoint's std (or that std), instead of playing its mean: how much of what it does
  its training noise changes (how many more falls, say);
* the humanoid games: agent0's walking speed, its centre of mass's ground speed over each
  0.5 s of its round after the first 1 s in which it stays up (torso above 0.8 m at both
  ends): a measure of the gait that the first 2 s's distance (which includes the start from
  a stand and any turn) is not.
"""

import collections
import os
import sys
from dataclasses import dataclass

import numpy as np
import tyro

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
import envs  # noqa: E402
from envs import shaping  # noqa: E402
from envs.core import Arenas  # noqa: E402
from envs.games import kick_and_defend as kd  # noqa: E402
from envs.opponents import PolicyOpponent, make_opponent  # noqa: E402


@dataclass
class Args:
    env_id: str = "RunToGoalAnts-v0"
    """the game (RunToGoal, Sumo and KickAndDefend have their own outcome kinds)"""
    agent0: str = "zoo:1"
    """the player diagnosed (opponent spec)"""
    agent1: str = "zero"
    """its opponent (opponent spec)"""
    arenas: int = 64
    """rounds, one per arena"""
    seed: int = 0
    """arena i is seeded seed + i"""
    high_z: float = 1.5
    """torso height counted as a jump (RunToGoal ants stand at about 0.5-0.7; Sumo adds the 0.5 ring)"""
    settle_steps: int = 50
    """steps left out of the torso statistics"""
    ball_ahead_prob: float = 0.0
    """KickAndDefend: the start curriculum's game options (envs/shaping.py; defaults: the rules' resets)"""
    ball_ahead_angle: float = 0.0
    """KickAndDefend: the curriculum ball's bearing U(-angle, angle) off the kicker's heading"""
    ball_ahead_distance: float = 1.5
    """KickAndDefend: the curriculum ball's distance U(0.5, this) m"""
    shot_prob: float = 0.0
    """KickAndDefend: the shooting stage's game options (envs/shaping.py): the share of shots"""
    shot_distance: float = 3.0
    """KickAndDefend: a shot's ball lies U(1.5, this) m in front of the goal line"""
    shot_steps: int = 150
    """KickAndDefend: a shot's round ends at this step"""
    shot_behind: float = 1.0
    """KickAndDefend: a shot's kicker starts U(0.5, this) m behind its ball"""
    max_steps: int = 0
    """a what-if, not the rules: rounds end at this step instead of the game's 500 (0: the game's)"""
    agent0_noise: str = "none"
    """none: agent0 plays its mean (as evaluated); own: it samples with its checkpoint's std (as trained); a number: with that log std"""


EARLY_S = 2.0  # seconds: how far and which way the kicker goes at first (KickAndDefend)
SPEED_WINDOW_S, SPEED_FROM_S = 0.5, 1.0  # seconds: the walking speed's windows, and the start they skip
BEARINGS = (("in front", 0.0, 60.0), ("to the side", 60.0, 120.0), ("behind", 120.0, 180.1))  # degrees


def outcome_kind(game, a, i, winner, touched) -> str:
    if game.env_id.startswith("Sumo"):
        dist = np.hypot(a.com[i, :, 0], a.com[i, :, 1])
        ends = [
            f"agent{s} {w}"
            for s in (0, 1)
            for w, hit in (("fell", a.torso_z[i, s] <= game.fall_z), ("left", dist[s] > game.radius[i]))
            if hit
        ]
        result = f"{'tie' if winner < 0 else 'win' if winner == 0 else 'loss'}: {' and '.join(ends) or 'timeout'}"
    elif game.env_id.startswith("KickAndDefend"):  # the rules' checks, in their order
        bpos, bvel = game.ball(a)
        if bpos[i, 0] > kd.GOAL_X and abs(bpos[i, 1]) <= kd.MOUTH_Y:
            result = "win: the ball in the goal"
        elif a.t[i] >= game.step_limit()[i]:
            result = "loss: step limit"
        elif bpos[i, 0] > kd.GOAL_X:
            result = "loss: the ball past the line outside the mouth"
        elif bvel[i, 0] < 0 and np.linalg.norm(bvel[i]) > kd.BACK_SPEED:
            result = "loss: the ball moving back"
        elif (a.torso_z[i] < kd.DOWN_Z).all():
            result = "loss: both down"
        else:
            result = "tie: keeper foul"
        if not result.startswith(("tie", "win", "loss")[winner + 1]):  # winner: -1 none, 0 kicker, 1 keeper
            raise RuntimeError(f"{result!r}, but the game's winner is {winner}: the rules changed, update this tool")
    else:
        result = (
            "win"
            if winner == 0
            else "loss"
            if winner == 1
            else "tie: step limit"
            if a.t[i] >= game.max_steps
            else "tie: both down"
        )
    return f"{result}, {'touched' if touched else 'no touch'}"


def main(args):
    names = [n for n in kd.KickAndDefend.own_options if n.startswith(("ball_ahead_", "shot_"))]  # the start's options
    curriculum = {k: getattr(args, k) for k in names}
    curriculum = {k: v for k, v in curriculum.items() if v != getattr(shaping.DEFAULTS, k)}
    if curriculum and not args.env_id.startswith("KickAndDefend"):
        raise SystemExit(f"error: {', '.join(curriculum)}: KickAndDefend's options, not {args.env_id}'s")
    game = envs.game_class(args.env_id)(**curriculum)
    if args.max_steps:  # how much a slow player's rounds would gain from more time
        game.max_steps = args.max_steps
    a = Arenas(game, args.arenas)
    a.seed([args.seed + i for i in range(args.arenas)])
    players = [
        make_opponent(
            spec, args.env_id, s, seed=args.seed + args.arenas + s, deterministic=s == 1 or args.agent0_noise == "none"
        )
        for s, spec in enumerate((args.agent0, args.agent1))
    ]
    if args.agent0_noise != "none":
        if not isinstance(players[0], PolicyOpponent):
            raise SystemExit(f"error: --agent0-noise needs a policy in seat 0, not {args.agent0!r}")
        if args.agent0_noise != "own":
            try:
                players[0].std = np.full_like(players[0].std, np.exp(float(args.agent0_noise)))
            except ValueError:
                raise SystemExit(f"error: --agent0-noise is none, own or a log std, not {args.agent0_noise!r}") from None
    obs = a.reset()
    if game.env_id.startswith("KickAndDefend"):  # the ball's bearing off the kicker's heading (+x at the reset)
        com0, bpos0 = a.com[:, 0, :2].copy(), game.ball(a)[0].copy()
        rel = bpos0[:, :2] - com0
        bearing = np.degrees(np.abs(np.arctan2(rel[:, 1], rel[:, 0])))
        start_distance, ball0 = np.linalg.norm(rel, axis=1), bpos0[:, 0]
        reached, ball_gain = np.full(args.arenas, np.inf), np.zeros(args.arenas)  # s; m, at each round's end
        down_at = np.full(args.arenas, np.inf)  # s: the kicker's torso first below the rules' DOWN_Z
        com_early = com0.copy()  # the kicker's centre of mass EARLY_S into its round (or at its end, if sooner)
        near_ball, near_kicker = [], []  # m/s toward the goal (x) of the ball and the kicker, up and within 1 m of it
        ball_fastest, com_prev = np.full(args.arenas, -np.inf), com0.copy()
    done = np.zeros(args.arenas, dtype=bool)
    kinds, z, high, x100 = collections.Counter(), [], np.zeros(args.arenas, dtype=bool), None
    first_touch, lost = None, np.zeros(args.arenas, dtype=bool)
    touched, win_steps = np.zeros(args.arenas, dtype=bool), []  # the agents touched during the round
    to_ball = np.full(args.arenas, np.inf)  # KickAndDefend: the kicker's closest approach to the ball
    humanoid = game.morphologies[0] == "humanoid"
    window = round(SPEED_WINDOW_S / game.physics.dt)
    com_window, up_window, speeds = None, None, []  # agent0's centre of mass at the window's start, up then; m/s
    while not done.all():
        obs, _, term, trunc, info = a.step(players[0].act(obs[:, 0]), players[1].act(obs[:, 1]))
        live = ~done
        if a.t[0] > args.settle_steps:
            z.append(a.torso_z[live, 0].copy())
            high |= live & (a.torso_z[:, 0] > args.high_z)
        if a.t[0] == 100:
            x100 = a.com[:, 0, 0].copy()
        touched |= live & a.contact("agents_touch")
        if game.env_id.startswith("KickAndDefend"):
            bpos, bvel = game.ball(a)
            d = np.linalg.norm(a.com[:, 0, :2] - bpos[:, :2], axis=1)
            to_ball = np.where(live, np.minimum(to_ball, d), to_ball)
            reached = np.where(live & (d < 0.5) & np.isinf(reached), a.t * game.physics.dt, reached)
            down_at = np.where(live & (a.torso_z[:, 0] < kd.DOWN_Z) & np.isinf(down_at), a.t * game.physics.dt, down_at)
            early = live & (a.t * game.physics.dt <= EARLY_S)  # an ended round plays on (Arenas has no autoreset), unmeasured
            com_early = np.where(early[:, None], a.com[:, 0, :2], com_early)
            vx = bvel[:, 0]
            close = live & (d < 1.0) & (a.torso_z[:, 0] >= kd.DOWN_Z)
            near_ball.append(vx[close])
            near_kicker.append((a.com[close, 0, 0] - com_prev[close, 0]) / game.physics.dt)
            ball_fastest = np.where(live, np.maximum(ball_fastest, vx), ball_fastest)
            com_prev = a.com[:, 0, :2].copy()
        if first_touch is None and game.env_id.startswith("Sumo"):
            first_touch = touched.copy()
        for i in np.flatnonzero((term | trunc) & live):
            kinds[outcome_kind(game, a, i, int(info["winner"][i]), touched[i])] += 1
            if game.env_id.startswith("KickAndDefend"):  # at its end (the arena plays on, unmeasured)
                ball_gain[i] = game.ball(a)[0][i, 0] - ball0[i]
            lost[i] = info["winner"][i] == 1
            if info["winner"][i] == 0:
                win_steps.append(int(a.t[i]))
        done |= term | trunc
        if humanoid and a.t[0] % window == 0 and a.t[0] * game.physics.dt >= SPEED_FROM_S:
            up = ~done & (a.torso_z[:, 0] > kd.DOWN_Z)  # round on, upright now (and at the window's start, below)
            if com_window is not None:
                ok = up & up_window
                speeds.append(np.linalg.norm(a.com[ok, 0, :2] - com_window[ok], axis=1) / SPEED_WINDOW_S)
            com_window, up_window = a.com[:, 0, :2].copy(), up
    starts = f", resets {' '.join(f'{k}={v}' for k, v in curriculum.items())}" if curriculum else ""
    starts += f", rounds of {game.max_steps} steps (the rules: {type(game).max_steps})" if args.max_steps else ""
    starts += f", agent0 sampling (noise: {args.agent0_noise})" if args.agent0_noise != "none" else ""
    print(f"{args.env_id}: {args.agent0} (agent0) vs {args.agent1} (agent1), {args.arenas} rounds, seed {args.seed}{starts}")
    for k, n in kinds.most_common():
        print(f"  {n:4d}  {k}")
    z = np.concatenate(z) if z else np.full(1, np.nan)
    q = np.quantile(z, [0.01, 0.5, 0.99, 1.0])
    print(
        f"  agent0 torso z after step {args.settle_steps}: 1% {q[0]:.2f}, median {q[1]:.2f}, 99% {q[2]:.2f}, max {q[3]:.2f}; "
        f"above {args.high_z} m at some time in {high.sum()} of {args.arenas} rounds"
    )
    if x100 is not None and args.env_id.startswith("RunToGoal"):
        q = np.quantile(x100, [0.1, 0.25, 0.5, 0.75, 0.9])
        print(
            "  agent0 x at step 100 (start -1, goal +4): 10% {:.1f}, 25% {:.1f}, median {:.1f}, 75% {:.1f}, 90% {:.1f}".format(
                *q
            )
        )
        if win_steps:
            print(f"  agent0's wins end at step: median {np.median(win_steps):.0f}")
    if humanoid:
        v = np.concatenate(speeds) if speeds else np.zeros(0)
        q = np.quantile(v, [0.1, 0.5, 0.9]) if len(v) else np.full(3, np.nan)
        print(
            f"  agent0's walking speed (centre of mass, per {SPEED_WINDOW_S} s up, from {SPEED_FROM_S:.0f} s on): "
            f"10% {q[0]:.2f}, median {q[1]:.2f}, 90% {q[2]:.2f} m/s over {len(v)} windows"
        )
    if game.env_id.startswith("KickAndDefend"):
        q = np.quantile(to_ball, [0.1, 0.5, 0.9])
        print(
            f"  agent0's closest approach to the ball: 10% {q[0]:.2f}, median {q[1]:.2f}, 90% {q[2]:.2f} m; "
            f"within 1 m in {(to_ball < 1).sum()} of {args.arenas} rounds, never within 2 m in {(to_ball >= 2).sum()}"
        )
        ok = np.isfinite(reached)
        q = np.quantile(reached[ok], [0.1, 0.5, 0.9]) if ok.any() else np.full(3, np.nan)
        g = np.quantile(ball_gain, [0.1, 0.5, 0.9])
        print(
            f"  agent0 within 0.5 m of the ball in {ok.sum()} of {args.arenas} rounds (median start "
            f"{np.median(start_distance):.2f} m away), after 10% {q[0]:.1f}, median {q[1]:.1f}, 90% {q[2]:.1f} s; "
            f"the ball's gain toward the goal: 10% {g[0]:.2f}, median {g[1]:.2f}, 90% {g[2]:.2f} m, "
            f"0.5 m or more in {(ball_gain >= 0.5).sum()} of {args.arenas}"
        )
        fell = np.isfinite(down_at)
        q = np.quantile(down_at[fell], [0.1, 0.5, 0.9]) if fell.any() else np.full(3, np.nan)
        print(
            f"  agent0 down (torso below {kd.DOWN_Z} m) in {fell.sum()} of {args.arenas} rounds, after 10% {q[0]:.1f}, "
            f"median {q[1]:.1f}, 90% {q[2]:.1f} s; {(fell & (reached < down_at)).sum()} of them after coming within 0.5 m of the ball"
        )
        parts = [(name, (bearing >= lo) & (bearing < hi)) for name, lo, hi in BEARINGS]
        print(
            "  within 0.5 m of the ball, by its bearing at the reset: "
            + ", ".join(f"{name} {(to_ball[m] < 0.5).sum()} of {m.sum()}" for name, m in parts)
        )
        moved = com_early - com0  # steering: progress toward the ball's start, by its bearing
        toward = np.einsum("ij,ij->i", moved, rel / np.maximum(start_distance, 1e-9)[:, None])
        print(
            f"  agent0's first {EARLY_S:.0f} s: centre of mass moved median {np.median(np.linalg.norm(moved, axis=1)):.2f} m; "
            "toward the ball's start, median by its bearing: "
            + ", ".join(f"{name} {np.median(toward[m]) if m.any() else np.nan:.2f} m" for name, m in parts)
        )
        vb, vk = np.concatenate(near_ball), np.concatenate(near_kicker)
        qb, qk = (np.quantile(v, [0.1, 0.5, 0.9]) if len(v) else np.full(3, np.nan) for v in (vb, vk))
        qf = np.quantile(ball_fastest, [0.1, 0.5, 0.9])
        print(
            f"  the ball's velocity toward the goal while agent0 is up within 1 m of it ({len(vb)} steps): "
            f"10% {qb[0]:.2f}, median {qb[1]:.2f}, 90% {qb[2]:.2f} m/s (agent0's own: 10% {qk[0]:.2f}, median {qk[1]:.2f}, "
            f"90% {qk[2]:.2f}); its fastest per round: 10% {qf[0]:.2f}, median {qf[1]:.2f}, 90% {qf[2]:.2f} m/s"
        )
    if first_touch is not None:
        n = first_touch.sum()
        print(
            f"  touching at the first step: {n} of {args.arenas} rounds; agent0 lost {lost[first_touch].sum()} of them "
            f"and {lost[~first_touch].sum()} of the other {args.arenas - n}"
        )
    return kinds


if __name__ == "__main__":
    main(tyro.cli(Args))
