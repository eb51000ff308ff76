"""Measure the shipped zoo again, in place: the `quality` block of every manifest.

    python tools/remeasure_zoo.py [--env-ids SumoAnts-v0 ...] --reason "why the numbers changed"

For when the engine changes under shipped checkpoints (a rule, the spawn, the physics): the
same measurement as `tools/ship_zoo.py` (rounds against `random` and `zero`, seed 0, both
players deterministic), the old numbers kept under `quality_history` with their date and the
reason they were replaced.
"""

import json
import os
import sys
import time
from dataclasses import dataclass, field

import tyro

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
from envs import ENV_IDS  # noqa: E402
from envs.evaluate import write_json  # noqa: E402
from envs.zoo import ZOO_DIR, available  # noqa: E402
from tools.ship_zoo import quality  # noqa: E402


@dataclass
class Args:
    reason: str
    """why the shipped numbers are measured again (kept with the old numbers)"""
    env_ids: list[str] = field(default_factory=list)
    """games to measure again (default: every game in the zoo)"""
    skip: list[str] = field(default_factory=list)
    """entries already measured under the current engine, as `<env_id>/agent<seat>_<id>`"""


def remeasure(path: str, reason: str) -> dict:
    with open(path) as f:
        m = json.load(f)
    seat = int(m["seat"][-1])
    episodes = m["quality"]["vs_random"]["episodes"]
    m.setdefault("quality_history", []).append(
        {"date": m.get("quality_date", m["date"]), "replaced_because": reason, "quality": m["quality"]}
    )
    m["quality"] = quality(m["env_id"], m["zoo"], seat, episodes)
    m["quality_date"] = time.strftime("%Y-%m-%d")
    write_json(path, m)
    return m


def main(args):
    games = args.env_ids or [g for g in ENV_IDS if available(g)]
    for env_id in games:
        if not available(env_id):
            raise SystemExit(f"{env_id}: nothing shipped for it in {ZOO_DIR}")
        for name in available(env_id):
            if f"{env_id}/{name}" in args.skip:
                continue
            m = remeasure(os.path.join(ZOO_DIR, env_id, name + ".json"), args.reason)
            q = {k: (v["win_rate"], v["non_loss_rate"]) for k, v in m["quality"].items()}
            print(env_id, m["zoo"], m["seat"], q, flush=True)


if __name__ == "__main__":
    main(tyro.cli(Args))
