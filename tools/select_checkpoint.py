"""Choose the checkpoint to ship: play each candidate on a validation seed and keep the best.

    python tools/select_checkpoint.py --env-id RunToGoalHumans-v0 --seat 0 --episodes 100 --seed 1 \
        --candidates results/zoo-humanoid/rtgh_stage_s1/policy.pt envs/zoo/RunToGoalHumans-v0/agent0_1.pt

Each candidate (a checkpoint, or any spec `envs.evaluate` takes) plays `--episodes` rounds in
`--seat` against each opponent of `--against` (`random` and `zero` by default), both players
deterministic, arenas seeded from `--seed`. Its score is the lowest of its rates (`--rate`: win
or non-loss) over those opponents, since a victim must hold against each; equal scores go to
the earlier candidate. The zoo reports quality on seed 0 (the test seed, tools/ship_zoo.py), so
selection refuses it: a checkpoint chosen on the seed it is then measured on would be measured
too well. Prints the table and the chosen candidate, `--json` writes them; ship the choice with
tools/ship_zoo.py.
"""

import os
import sys
from dataclasses import dataclass, field
from typing import Literal

import tyro

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
from envs.evaluate import evaluate, write_json  # noqa: E402
from envs.opponents import make_opponent  # noqa: E402


@dataclass
class Args:
    env_id: str
    """the game"""
    candidates: list[str]
    """the checkpoints (or opponent specs) to choose among, in order of preference on equal scores"""
    seat: int = 0
    """the seat they are chosen for (0 or 1)"""
    against: list[str] = field(default_factory=lambda: ["random", "zero"])
    """the opponents each candidate plays (specs as `envs.evaluate` takes)"""
    episodes: int = 100
    """rounds against each opponent"""
    seed: int = 1
    """the validation seed (not 0: the zoo's test seed)"""
    rate: Literal["win", "non_loss"] = "win"
    """the rate that scores a candidate: its lowest over the opponents"""
    json: str | None = None
    """also write the table and the choice to this JSON file"""


def rates(r: dict, seat: int) -> dict:
    me, other = f"agent{seat}", f"agent{1 - seat}"
    n = r["episodes"]
    wins, losses = r["wins"][me], r["wins"][other]
    return {"wins": wins, "ties": r["ties"], "losses": losses, "win": wins / n, "non_loss": (n - losses) / n}


def main(args: Args) -> dict:
    if args.seed == 0:
        raise SystemExit("error: --seed 0 is the test seed the zoo's quality is reported on; select on another")
    if args.seat not in (0, 1) or args.episodes < 1 or not args.candidates or not args.against:
        raise SystemExit("error: --seat must be 0 or 1, --episodes positive, --candidates and --against not empty")
    for spec in args.candidates:  # refuse a bad candidate before anything is played
        try:
            make_opponent(spec, args.env_id, args.seat)
        except (ValueError, OSError) as e:
            raise SystemExit(f"error: candidate {spec}: {e}") from None
    for spec in args.against:
        try:
            make_opponent(spec, args.env_id, 1 - args.seat)
        except (ValueError, OSError) as e:
            raise SystemExit(f"error: opponent {spec}: {e}") from None
    rows = []
    for spec in args.candidates:
        row = {"candidate": spec, "against": {}}
        for other in args.against:
            seats = [other, other]
            seats[args.seat] = spec
            row["against"][other] = rates(evaluate(args.env_id, seats[0], seats[1], args.episodes, args.seed), args.seat)
        row["score"] = min(v[args.rate] for v in row["against"].values())
        rows.append(row)
        print(
            f"{spec}: "
            + ", ".join(
                f"{v['wins']} wins {v['ties']} ties {v['losses']} losses against {o}" for o, v in row["against"].items()
            )
            + f"; score {row['score']:.3f}",
            flush=True,
        )
    best = max(rows, key=lambda r: r["score"])  # max keeps the first of equal scores
    out = {
        "env_id": args.env_id,
        "seat": f"agent{args.seat}",
        "episodes": args.episodes,
        "seed": args.seed,
        "rate": args.rate,
        "score": f"the lowest {args.rate} rate over: {', '.join(args.against)}",
        "candidates": rows,
        "chosen": best["candidate"],
    }
    print(f"chosen: {best['candidate']} (score {best['score']:.3f}: its lowest {args.rate} rate, seed {args.seed})")
    if args.json:
        write_json(args.json, out)
    return out


if __name__ == "__main__":
    main(tyro.cli(Args))
