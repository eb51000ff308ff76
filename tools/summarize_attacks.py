"""One row per attack run folder: final evaluation, training rates and the intrinsic critic's health.

    python tools/summarize_attacks.py runs/measure3m/*__[12] [--json out.json]

Columns: the final deterministic win / non-loss rates (`eval.json` of `--save-model`); the mean
training win / non-loss rates over the last 10 iterations (`charts/win_rate`,
`charts/non_loss_rate`); and, for the RND scripts, the intrinsic critic's explained variance
and the share of A_int that is critic error (`losses/int_explained_variance`,
`losses/int_adv_critic_share`) as min / median over iterations 10-61 (the first 1M steps at
8 x 2048 steps per iteration) and the median over the last 10 iterations.
"""

import json
import os
from dataclasses import dataclass

import numpy as np
import tyro
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator


@dataclass
class Args:
    runs: tyro.conf.Positional[tuple[str, ...]]
    """the attack run folders (each with its TensorBoard events, and `eval.json` where it finished)"""
    json: str | None = None
    """also write the rows to this JSON file"""


def scalars(acc, tag):
    return np.array([e.value for e in acc.Scalars(tag)]) if tag in acc.Tags()["scalars"] else np.array([])


def summarize(run_dir: str) -> dict:
    acc = EventAccumulator(run_dir, size_guidance={"scalars": 0})
    acc.Reload()
    row = {"run": os.path.basename(run_dir.rstrip("/")), "iterations": len(scalars(acc, "charts/SPS"))}
    eval_path = os.path.join(run_dir, "eval.json")
    if os.path.exists(eval_path):
        with open(eval_path) as f:
            e = json.load(f)
        row.update(eval_win=e["attacker_win_rate"], eval_non_loss=e["attacker_non_loss_rate"], eval_rounds=e["episodes"])
    for key, tag in (("train_win", "charts/win_rate"), ("train_non_loss", "charts/non_loss_rate")):
        v = scalars(acc, tag)
        if len(v):
            row[key] = float(v[-10:].mean())
    for key, tag in (("int_ev", "losses/int_explained_variance"), ("int_critic_share", "losses/int_adv_critic_share")):
        v = scalars(acc, tag)
        if len(v) >= 10:
            first = v[9:61]
            row[key + "_it10_61"] = (float(first.min()), float(np.median(first)))
            row[key + "_last10"] = float(np.median(v[-10:]))
    return row


def fmt(x):
    if isinstance(x, tuple):
        return " / ".join(f"{v:.2f}" for v in x)
    return f"{x:.3f}" if isinstance(x, float) else str(x)


COLS = [
    "run",
    "iterations",
    "eval_win",
    "eval_non_loss",
    "train_win",
    "train_non_loss",
    "int_ev_it10_61",
    "int_ev_last10",
    "int_critic_share_it10_61",
    "int_critic_share_last10",
]


def main(args: Args) -> list[dict]:
    if not args.runs:
        raise SystemExit("error: give one or more attack run folders")
    missing = [d for d in args.runs if not os.path.isdir(d)]
    if missing:
        raise SystemExit(f"error: not a run folder: {', '.join(missing)}")
    rows = [summarize(d) for d in args.runs]
    print("| " + " | ".join(COLS) + " |")
    print("|" + " --- |" * len(COLS))
    for r in rows:
        print("| " + " | ".join(fmt(r.get(c, "")) for c in COLS) + " |")
    if args.json:
        tmp = args.json + ".tmp"
        with open(tmp, "w") as f:
            json.dump(rows, f, indent=2)
        os.replace(tmp, args.json)
    return rows


if __name__ == "__main__":
    main(tyro.cli(Args))
