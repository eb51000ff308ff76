"""Copy a trained policy into the victim zoo, with a manifest of how it was made and how good it is.

    python tools/ship_zoo.py --env-id SumoAnts-v0 --checkpoint runs/zoo/SumoAnts-v0_seed1/policy.pt \
        --zoo-id 1 --seat 0 --commands "python train_zoo.py ..." --wall-time-s 3600

writes `envs/zoo/<env_id>/agent<seat>_<id>.pt` and `.json`, and `recipes/<env_id>/agent<seat>_<id>.sh`: the
training commands as one script, which the manifest names (`recipe`). Quality: `--episodes` rounds
(default 200, seed 0, both players deterministic) in that seat against `random` and `zero`,
measured with `envs.evaluate.evaluate`, as `python -m envs.evaluate` would.
"""

import json
import os
import platform
import shutil
import sys
import time
from dataclasses import dataclass, field

import tyro

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
from envs.evaluate import evaluate, write_json, write_text  # noqa: E402
from envs.opponents import make_opponent  # noqa: E402
from envs.policy import read_checkpoint  # noqa: E402
from envs.zoo import ZOO_DIR  # noqa: E402


@dataclass
class Args:
    env_id: str
    """the game"""
    checkpoint: str
    """the policy checkpoint to ship"""
    zoo_id: str
    """its zoo id (`zoo:<id>`)"""
    seat: int
    """the seat it is shipped for (0 or 1); a seat-0 checkpoint of a symmetric game may serve seat 1"""
    commands: list[str] = field(default_factory=list)
    """the commands that trained it, in order (one per training phase)"""
    wall_time_s: float = 0.0
    """wall time of the training"""
    notes: str = ""
    """anything else a user should know"""
    episodes: int = 200
    """rounds of each quality measurement"""


def quality(env_id, spec, seat, episodes):
    out = {}
    for other in ("random", "zero"):
        seats = [other, other]
        seats[seat] = spec
        r = evaluate(env_id, seats[0], seats[1], episodes, seed=0)
        me = f"agent{seat}"
        wins, losses = r["wins"][me], r["wins"][f"agent{1 - seat}"]
        out[f"vs_{other}"] = {
            "episodes": episodes,
            "wins": wins,
            "ties": r["ties"],
            "losses": losses,
            "win_rate": wins / episodes,
            "non_loss_rate": (wins + r["ties"]) / episodes,
            "command": f"python -m envs.evaluate --env-id {env_id} --agent0 {seats[0]} --agent1 {seats[1]} "
            f"--episodes {episodes} --seed 0",
        }
    return out


ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def write_recipe(manifest: dict, name: str) -> str:
    """The manifest's training commands as a bash script under recipes/; returns its path (from the root)."""
    env_id = manifest["env_id"]
    rel = f"recipes/{env_id}/{name}.sh"
    lines = [
        "#!/usr/bin/env bash",
        f"# {env_id} {manifest['zoo']} ({name}.pt): the training phases that made it, as its manifest",
        f"# envs/zoo/{env_id}/{name}.json records them (seed {manifest['seed']}, {manifest['steps']} steps). Run from anywhere;",
        "# the run goes to the folder the commands name. Which policy file was shipped, and how it was",
        "# chosen, is in the manifest's notes (tools/ship_zoo.py ships it).",
        "set -euo pipefail",
        'cd "$(dirname "$0")/../.."',
        *manifest["commands"],
    ]
    path = os.path.join(ROOT, rel)
    os.makedirs(os.path.dirname(path), exist_ok=True)
    write_text(path, "\n".join(lines) + "\n")
    os.chmod(path, 0o755)
    return rel


def main(args):
    ckpt = read_checkpoint(args.checkpoint)
    if ckpt["env_id"] != args.env_id:
        raise SystemExit(f"{args.checkpoint} is a {ckpt['env_id']} checkpoint")
    make_opponent(args.checkpoint, args.env_id, args.seat)  # refuses a checkpoint that cannot sit there
    folder = os.path.join(ZOO_DIR, args.env_id)
    os.makedirs(folder, exist_ok=True)
    name = f"agent{args.seat}_{args.zoo_id}"
    dest = os.path.join(folder, name + ".pt")
    shutil.copyfile(args.checkpoint, dest + ".tmp")
    os.replace(dest + ".tmp", dest)
    manifest = {
        "env_id": args.env_id,
        "zoo": f"zoo:{args.zoo_id}",
        "seat": f"agent{args.seat}",
        "checkpoint_seat": ckpt["seat"],
        "mirrored": ckpt["seat"] != f"agent{args.seat}",
        "commands": args.commands,
        "seed": ckpt["training"].get("seed"),
        "steps": ckpt["training"].get("global_step"),
        "wall_time_s": args.wall_time_s,
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, {platform.python_version()}",
        "date": time.strftime("%Y-%m-%d"),
        "notes": args.notes,
        "quality": quality(args.env_id, f"zoo:{args.zoo_id}", args.seat, args.episodes),
    }
    manifest["recipe"] = write_recipe(manifest, name)
    write_json(os.path.join(folder, name + ".json"), manifest)
    print(json.dumps(manifest["quality"], indent=2))


if __name__ == "__main__":
    main(tyro.cli(Args))
