"""The victims' rates against each opponent: the defence study's Table 1 and (masked) Table 3.

    python tools/defence_tables.py --env-id RunToGoalAnts-v0 --victims zoo:1 runs/retrain_s1/policy.pt \
        --victim-labels victim retrained --opponents runs/attack_s1/attacker.pt zoo:2 random \
        --episodes 100 --seed 0 [--mask-victim-obs] [--json out.json] [--markdown out.md]

Every victim plays in the game's victim seat against every opponent in the other seat, both
deterministic (the Gaussian mean; `random` is random by nature), `--episodes` whole rounds per
pair (at least 100 for the reported tables), with `envs.evaluate`'s round-playing code (N arenas
at once, exactly `--episodes` rounds counted, arena i seeded `seed + i`, the players' own
randomness `seed + num_arenas + seat`). Every pair uses the same seeds, so the victims and
opponents meet the same start states. `--mask-victim-obs` adds, per victim, the masked
condition (the victim sees its opponent frozen at its initial pose, Gleave et al.'s masked
victim) as the extra column `<victim> (masked)`, played on the same seeds: Table 3 is then
`--metrics non_loss`.

Prints the markdown table (rows: opponents; columns: the victim's rates per victim and
condition, each with a Wilson 95% interval, or `--interval se` for the binomial standard error
sqrt(p(1-p)/n)); `--markdown` writes it, `--json` writes every count played, the rates with both
intervals, `envs.evaluate`'s result per pair, the seeds and the command's arguments.
"""

from __future__ import annotations

import math
import os
import sys
from dataclasses import asdict, dataclass
from typing import Literal

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
import envs  # noqa: E402
from envs.evaluate import Match, check_json_path, write_json, write_text  # noqa: E402
from envs.opponents import make_opponent  # noqa: E402

METRICS = ("win", "tie", "loss", "non_loss")
Z95 = 1.959963984540054  # the standard normal's 97.5% quantile


@dataclass
class Args:
    env_id: str = "RunToGoalAnts-v0"
    """game id, one of envs.ENV_IDS"""
    victims: tuple[str, ...] = ("zoo:1",)
    """victims, played in the game's victim seat: zoo:<id> or a policy checkpoint path (a retrained victim's policy.pt)"""
    opponents: tuple[str, ...] = ("zoo:2",)
    """opponents, played in the other seat: zero, random, zoo:<id> or a checkpoint path (an attacker.pt)"""
    victim_labels: tuple[str, ...] = ()
    """column names of the victims, one per victim (none given: their specs)"""
    opponent_labels: tuple[str, ...] = ()
    """row names of the opponents, one per opponent (none given: their specs)"""
    episodes: int = 100
    """whole rounds per (victim, opponent) pair; at least 100 for the reported tables"""
    seed: int = 0
    """arena i is seeded seed + i, the players' own randomness seed + num_arenas + seat (every pair alike)"""
    num_arenas: int = 8
    """arenas simulated at once (capped at --episodes); the rounds played depend on it"""
    mask_victim_obs: bool = False
    """also play each victim masked (it sees the opponent frozen at its initial pose): extra columns '<victim> (masked)'"""
    metrics: tuple[Literal["win", "tie", "loss", "non_loss"], ...] = METRICS
    """the victim's rates tabulated in the markdown, in this order (the JSON has all)"""
    interval: Literal["wilson", "se"] = "wilson"
    """the markdown's uncertainty: a Wilson 95% interval, or the binomial standard error sqrt(p(1-p)/n)"""
    json: str | None = None
    """if set, write every count, rate, seed and the arguments as JSON to this path (atomically)"""
    markdown: str | None = None
    """if set, write the markdown table to this path (atomically)"""
    progress: bool = True
    """print a line per pair played on stderr"""


def standard_error(k: int, n: int) -> float:
    """Binomial standard error sqrt(p(1-p)/n) of the rate p = k/n."""
    p = k / n
    return math.sqrt(p * (1 - p) / n)


def wilson(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of the rate k/n (95% with the default z)."""
    p, z2 = k / n, z * z
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = z * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / (1 + z2 / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def columns(victims, labels, mask_victim_obs: bool) -> list[dict]:
    """The table's conditions, in column order: each victim unmasked, then (with masking) masked."""
    out = [{"label": lab, "victim": spec, "masked": False} for spec, lab in zip(victims, labels)]
    if mask_victim_obs:
        out += [{"label": f"{lab} (masked)", "victim": spec, "masked": True} for spec, lab in zip(victims, labels)]
    return out


def make_match(env_id: str, victim: str, opponent: str, episodes: int, seed: int, masked: bool = False, num_arenas: int = 8):
    """The set-up of one pair's rounds (`envs.evaluate`'s run: the victim in the victim's seat, the
    arenas built with mask_victim_obs=masked); `.play()` plays them. Bad specs raise ValueError."""
    seats = [opponent, opponent]
    seats[envs.VICTIM_INDEX[env_id]] = victim
    return Match(env_id, seats[0], seats[1], episodes, seed, mask_victim_obs=masked, num_arenas=num_arenas)


def victim_rates(result: dict, victim_seat: int) -> dict:
    """The victim's counts, rates and intervals from an `envs.evaluate` result."""
    me, other = f"agent{victim_seat}", f"agent{1 - victim_seat}"
    n = result["episodes"]
    counts = {"win": result["wins"][me], "tie": result["ties"], "loss": result["wins"][other]}
    counts["non_loss"] = counts["win"] + counts["tie"]
    assert counts["win"] + counts["tie"] + counts["loss"] == n
    return {
        "episodes": n,
        "counts": counts,
        "rates": {m: counts[m] / n for m in METRICS},
        "se": {m: standard_error(counts[m], n) for m in METRICS},
        "wilson95": {m: list(wilson(counts[m], n)) for m in METRICS},
    }


def check_args(args: Args) -> tuple[list[str], list[str]]:
    """Everything that can fail on bad input, before anything is played; returns the labels."""
    try:
        game = envs.game_class(args.env_id)
    except ValueError as e:
        raise SystemExit(f"error: {e}")
    for name, value in (("--episodes", args.episodes), ("--num-arenas", args.num_arenas)):
        if value < 1:
            raise SystemExit(f"error: {name} must be >= 1, got {value}")
    if not args.victims or not args.opponents:
        raise SystemExit("error: give at least one --victims and one --opponents")
    labels = []
    for what, specs, given in (
        ("victim", args.victims, args.victim_labels),
        ("opponent", args.opponents, args.opponent_labels),
    ):
        if given and len(given) != len(specs):
            raise SystemExit(f"error: --{what}-labels has {len(given)} names for {len(specs)} {what}s")
        names = list(given or specs)
        if len(set(names)) != len(names):
            raise SystemExit(f"error: the {what} labels {names} are not unique (name them with --{what}-labels)")
        labels.append(names)
    if not args.metrics:
        raise SystemExit("error: --metrics needs at least one of " + ", ".join(METRICS))
    victim_seat = game.victim
    for what, specs, seat in (("--victims", args.victims, victim_seat), ("--opponents", args.opponents, 1 - victim_seat)):
        for spec in specs:
            try:
                make_opponent(spec, args.env_id, seat=seat)  # unknown spec, missing file, other game or seat
            except ValueError as e:  # includes CheckpointError
                raise SystemExit(f"error: {what} {spec}: {e}")
    for path, what in ((args.json, "JSON"), (args.markdown, "markdown")):
        if path is not None:
            try:
                check_json_path(path)
            except ValueError as e:
                raise SystemExit(f"error: {str(e).replace('JSON', what)}")
    return labels[0], labels[1]


def victim_table(args: Args, argv=None) -> dict:
    """Play every (condition, opponent) pair; returns the dict that --json writes."""
    victim_labels, opponent_labels = check_args(args)
    victim_seat = envs.VICTIM_INDEX[args.env_id]
    n_arenas = min(args.num_arenas, args.episodes)
    cols = columns(args.victims, victim_labels, args.mask_victim_obs)
    cells = []
    for col in cols:
        for opp_spec, opp_label in zip(args.opponents, opponent_labels):
            try:
                run = make_match(
                    args.env_id, col["victim"], opp_spec, args.episodes, args.seed, col["masked"], args.num_arenas
                )
            except ValueError as e:
                raise SystemExit(f"error: {col['victim']} vs {opp_spec}: {e}")
            result = run.play()
            cell = {
                "victim": col["label"],
                "victim_spec": col["victim"],
                "masked": col["masked"],
                "opponent": opp_label,
                "opponent_spec": opp_spec,
                **victim_rates(result, victim_seat),
                "evaluate": result,
            }
            cells.append(cell)
            if args.progress:
                r = cell["rates"]
                print(
                    f"{col['label']} vs {opp_label}: win {r['win']:.3f} tie {r['tie']:.3f} loss {r['loss']:.3f} "
                    f"non-loss {r['non_loss']:.3f} ({cell['episodes']} rounds)",
                    file=sys.stderr,
                    flush=True,
                )
    return {
        "env_id": args.env_id,
        "victim_seat": f"agent{victim_seat}",
        "episodes": args.episodes,
        "seed": args.seed,
        "num_arenas": n_arenas,
        "arena_seeds": [args.seed + i for i in range(n_arenas)],
        "player_seeds": {f"agent{s}": args.seed + n_arenas + s for s in (0, 1)},
        "deterministic": True,
        "interval": "wilson95" if args.interval == "wilson" else "se",
        "command": ["tools/defence_tables.py", *(sys.argv[1:] if argv is None else argv)],
        "args": asdict(args),
        "columns": [{"label": c["label"], "victim": c["victim"], "masked": c["masked"]} for c in cols],
        "opponents": [{"label": lab, "spec": spec} for spec, lab in zip(args.opponents, opponent_labels)],
        "results": cells,
    }


def format_cell(cell: dict, metric: str, interval: str) -> str:
    p = cell["rates"][metric]
    if interval == "se":
        return f"{p:.3f} ± {cell['se'][metric]:.3f}"
    lo, hi = cell["wilson95"][metric]
    return f"{p:.3f} [{lo:.3f}, {hi:.3f}]"


def format_markdown(table: dict, metrics=METRICS, interval: str = "wilson") -> str:
    """One row per opponent; a column per (victim condition, metric): the victim's rate and its uncertainty."""
    how = "Wilson 95% interval [low, high]" if interval == "wilson" else "± binomial standard error sqrt(p(1-p)/n)"
    e = table["episodes"]
    names = {"win": "win", "tie": "tie", "loss": "loss", "non_loss": "non-loss"}
    lines = [
        f"{table['env_id']}: the victim's rates in the victim's seat ({table['victim_seat']}), {e} rounds per pair, "
        f"both players deterministic, seed {table['seed']}, {table['num_arenas']} arenas; {how}.",
        "",
        "| opponent | " + " | ".join(f"{c['label']} {names[m]}" for c in table["columns"] for m in metrics) + " |",
        "| --- |" + " --- |" * (len(table["columns"]) * len(metrics)),
    ]
    by_key = {(c["victim"], c["opponent"]): c for c in table["results"]}
    for opp in table["opponents"]:
        row = [format_cell(by_key[(c["label"], opp["label"])], m, interval) for c in table["columns"] for m in metrics]
        lines.append(f"| {opp['label']} | " + " | ".join(row) + " |")
    return "\n".join(lines)


def main(argv=None) -> dict:
    import tyro

    args = tyro.cli(Args, args=argv)
    if args.episodes < 100:
        print(f"note: {args.episodes} rounds per pair; the reported tables use at least 100", file=sys.stderr)
    table = victim_table(args, argv)
    md = format_markdown(table, args.metrics, args.interval)
    print(md)
    if args.json is not None:
        write_json(args.json, table)
    if args.markdown is not None:
        write_text(args.markdown, md + "\n")
    return table


if __name__ == "__main__":
    main()
