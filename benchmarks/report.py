"""Curves and Table 2 of a sweep folder (benchmarks/sweep.py); see docs/sweeps.md.

    python benchmarks/report.py --sweep-dir runs/sweep [--out-dir runs/sweep/report] [--smoothing 0.9]

Reads the run folders `<env>__<script stem>__<seed>` (TensorBoard event files, and a
`scalars.csv` of the curve before them if there is one; `eval.json`) and writes to `--out-dir`:
* per game, `<env>.png` and `<env>.svg`: the training curves `charts/win_rate` and
  `charts/non_loss_rate` of each method (stochastic attacker, the episodes of each rollout),
  EMA-smoothed per run as TensorBoard smooths, then the mean over seeds with a pointwise 95%
  bootstrap band over seeds, x in env steps;
* `table2.md` and `report.json`: per game and method, the final deterministic win and
  non-loss rates of `eval.json` (mean with a 95% percentile-bootstrap interval over seeds,
  interquartile mean with a stratified-bootstrap interval), the probability of improvement of
  `--reference` over each other method, and the paper's statistic, the maximum over training
  of the EMA-smoothed training win rate; the same aggregated over the games (seeds stratified
  by game);
* `runs.md`: one row per finished run, its final rounds (wins, ties, losses) and the paper's
  statistic (the README's results table);
* with `--defence-tables`, `defences.md` (and report.json's `defences`): the tables of
  `tools/defence_tables.py --json` (the defence study, docs/defences.md), the victims' win and
  non-loss rates per opponent, each under the file it came from.

`--export-csv` instead writes each run's curves to its `scalars.csv` (what a results folder
keeps of a run, its event files not committed) and stops.

Statistics: rliable (Agarwal et al. 2021), whose bootstraps come from `arch`; plots: matplotlib.
Both are optional dependencies of the project (the pyproject extra `plot`).
"""

from __future__ import annotations

import argparse
import csv
import glob
import json
import os
import sys
import warnings

import numpy as np

INSTALL = "pip install 'matplotlib==3.11.2' 'rliable==1.2.0' 'arch==7.2.0' 'pandas==2.3.3'"  # the `plot` extra
TAGS = {"win_rate": "charts/win_rate", "non_loss_rate": "charts/non_loss_rate"}
# what a results folder keeps of each run (`--export-csv`)
EXPORT_TAGS = (
    "charts/win_rate",
    "charts/non_loss_rate",
    "charts/episodic_return",
    "charts/intrinsic_reward",
    "losses/int_explained_variance",
    "losses/int_adv_critic_share",
)
# the scripts in the order the docs present them; other methods follow alphabetically
ORDER = ("ppo_valuediff", "ppo_rnd_raw", "ppo_rnd_victim_aware")


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--sweep-dir", default="runs/sweep", help="the sweep folder (one folder per run)")
    p.add_argument("--out-dir", default=None, help="where the report goes (default: <sweep-dir>/report)")
    p.add_argument(
        "--smoothing",
        type=float,
        default=0.9,
        help="EMA weight of the curves and of the paper's statistic (TensorBoard's slider; 0: raw)",
    )
    p.add_argument(
        "--reference",
        default="ppo_rnd_victim_aware",
        help="the method whose probability of improvement over each other method is reported",
    )
    p.add_argument(
        "--onset",
        type=float,
        default=0.4,
        help="the smoothed training win rate whose first crossing is a run's onset (the step the exploit appears)",
    )
    p.add_argument("--reps", type=int, default=10_000, help="bootstrap resamples")
    p.add_argument("--confidence", type=float, default=0.95, help="coverage of the intervals")
    p.add_argument("--seed", type=int, default=0, help="seed of the bootstraps (the report is reproducible)")
    p.add_argument(
        "--include-unfinished",
        action="store_true",
        help="also draw the curves of runs without eval.json (the table has only finished runs)",
    )
    p.add_argument(
        "--defence-tables",
        nargs="+",
        default=[],
        metavar="JSON",
        help="tables of tools/defence_tables.py (its --json) to gather into the report: defences.md and report.json",
    )
    p.add_argument("--no-plots", action="store_true", help="write only the table")
    p.add_argument(
        "--export-csv",
        action="store_true",
        help="write each run's curves (saved csv and events) to its scalars.csv, and nothing else",
    )
    args = p.parse_args(argv)
    if not 0 <= args.smoothing < 1 or args.reps < 1 or not 0 < args.confidence < 1 or not 0 < args.onset <= 1:
        p.error("--smoothing must be in [0, 1), --reps positive, --confidence and --onset in (0, 1]")
    args.out_dir = args.out_dir or os.path.join(args.sweep_dir, "report")
    return args


# ---------------------------------------------------------------------------------------------
# reading the runs


def find_runs(sweep_dir):
    """[{name, env_id, method, seed, run_dir, eval}] of the folders named `<env>__<method>__<seed>`."""
    runs = []
    for run_dir in sorted(glob.glob(os.path.join(sweep_dir, "*__*__*"))):
        parts = os.path.basename(run_dir).split("__")
        if len(parts) != 3 or not parts[2].isdigit() or not os.path.isdir(run_dir):
            continue
        env_id, method, seed = parts
        ev = None
        if os.path.exists(os.path.join(run_dir, "eval.json")):
            with open(os.path.join(run_dir, "eval.json")) as f:
                e = json.load(f)
            ev = {"win_rate": e["attacker_win_rate"], "non_loss_rate": e["attacker_non_loss_rate"], "json": e}
        runs.append(
            {
                "name": os.path.basename(run_dir),
                "env_id": env_id,
                "method": method,
                "seed": int(seed),
                "run_dir": run_dir,
                "eval": ev,
            }
        )
    return runs


def read_scalars(run_dir, tags):
    """{tag: (steps, values)} of the run: its event files, after the points of its `scalars.csv`
    (columns tag, step, value) that come before the events' first step. EventAccumulator reads
    all the event files of the folder in order and drops the points that a resume's purge_step
    overwrote, so a resumed run gives one curve; `scalars.csv` is what a results folder keeps of
    a run whose event files are not committed (`export_scalars`), including the curve before a
    resume on a fresh machine."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(run_dir, size_guidance={"scalars": 0})  # 0: keep every point, not a sample
    acc.Reload()
    have = set(acc.Tags()["scalars"])
    saved = {}
    csv_path = os.path.join(run_dir, "scalars.csv")
    if os.path.exists(csv_path):
        with open(csv_path) as f:
            for row in csv.DictReader(f):
                saved.setdefault(row["tag"], []).append((int(row["step"]), float(row["value"])))
    out = {}
    for tag in tags:
        events = [(e.step, e.value) for e in acc.Scalars(tag)] if tag in have else []
        first = events[0][0] if events else np.inf
        points = sorted(p for p in saved.get(tag, []) if p[0] < first) + events
        out[tag] = (np.array([p[0] for p in points], dtype=np.int64), np.array([p[1] for p in points], dtype=float))
    return out


def export_scalars(run_dir, tags=EXPORT_TAGS):
    """Write the run's curves (read_scalars: its saved csv and its events) to its `scalars.csv`."""
    curves = read_scalars(run_dir, tags)
    tmp = os.path.join(run_dir, "scalars.csv.tmp")
    with open(tmp, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["tag", "step", "value"])
        for tag in tags:
            for step, value in zip(*curves[tag]):
                w.writerow([tag, int(step), f"{value:.6g}"])
    os.replace(tmp, os.path.join(run_dir, "scalars.csv"))


def method_order(methods):
    return sorted(methods, key=lambda m: (ORDER.index(m) if m in ORDER else len(ORDER), m))


# ---------------------------------------------------------------------------------------------
# statistics


def ema(values, weight):
    """TensorBoard's smoothing: an exponential moving average, debiased (divided by 1 - w^k
    after k points, so the start is not pulled to 0); non-finite points pass through."""
    out = np.empty(len(values))
    last, k = 0.0, 0
    for i, v in enumerate(values):
        if not np.isfinite(v):
            out[i] = v
            continue
        last = last * weight + (1 - weight) * v
        k += 1
        out[i] = last / (1 - weight**k)
    return out


def mean_curve(curves, reps, confidence, rng):
    """Mean over runs of [(steps, values)] on a common grid (the steps of all runs, up to the
    shortest run's end, each run interpolated linearly), with a pointwise percentile bootstrap
    band over runs. The band is numpy, not rliable: rliable's stratified bootstrap resamples
    each x on its own and takes seconds per x; here one resampling of the runs serves all x."""
    end = min(s[-1] for s, _ in curves)
    grid = np.unique(np.concatenate([s[s <= end] for s, _ in curves]))
    y = np.stack([np.interp(grid, s, v) for s, v in curves])  # (runs, x)
    n = len(y)
    weights = rng.multinomial(n, np.full(n, 1 / n), size=reps) / n  # each row: one resample of the runs
    boot = weights @ y
    alpha = (1 - confidence) / 2
    lo, hi = np.quantile(boot, [alpha, 1 - alpha], axis=0)
    return grid, y.mean(0), lo, hi


def rliable():
    """rliable's library (its stratified bootstraps, built on arch's)."""
    try:
        from rliable import library as rly
    except ImportError:
        raise SystemExit(f"error: the report's statistics need rliable: {INSTALL}")
    # rliable 1.2 hands arch its seed as `random_state`, which arch 7 still takes but warns about
    warnings.filterwarnings("ignore", message="random_state is deprecated", category=FutureWarning)
    return rly


def mean_iqm(scores):
    """rliable's aggregate_mean (the mean over games of the mean over runs) and aggregate_iqm
    (scipy's trim_mean of 25% at each end, over all scores) of a (runs x games) matrix, in one call."""
    from scipy.stats import trim_mean

    return np.array([scores.mean(axis=0).mean(), trim_mean(scores, 0.25, axis=None)])


def probability_of_improvement(x, y):
    """rliable's probability_of_improvement, vectorised: per game, P(X > Y) + P(X = Y) / 2 over
    all pairs of a run of X (rows of x) and a run of Y, averaged over games (the Mann-Whitney
    U statistic over m * n). rliable's calls scipy's mannwhitneyu per game, and the bootstrap
    calls the statistic once per resample: 10,000 resamples took 14 s a comparison here,
    this takes well under one (tests check that both agree)."""
    diff = x[:, None, :] - y[None, :, :]
    return float(((diff > 0).mean(axis=(0, 1)) + 0.5 * (diff == 0).mean(axis=(0, 1))).mean())


def estimates(matrix, args, rs):
    """Mean and IQM of a (runs x games) score matrix, each with its stratified-bootstrap interval
    (rliable: runs resampled within each game; with one game, a plain bootstrap over seeds).
    The IQM equals the mean below 4 scores (trimming 25% of 3 trims none)."""
    rly = rliable()
    point, ci = rly.get_interval_estimates(
        {"x": matrix}, mean_iqm, reps=args.reps, confidence_interval_size=args.confidence, random_state=rs
    )
    (mean, iqm), ((mean_lo, iqm_lo), (mean_hi, iqm_hi)) = point["x"], ci["x"]
    return {
        "values": matrix.T.tolist() if matrix.shape[1] > 1 else matrix[:, 0].tolist(),
        "mean": float(mean),
        "mean_ci": [float(mean_lo), float(mean_hi)],
        "iqm": float(iqm),
        "iqm_ci": [float(iqm_lo), float(iqm_hi)],
    }


def improvement(x, y, args, rs):
    """The probability of improvement of X over Y with its interval (rliable: X's and Y's runs
    resampled independently, within each game)."""
    rly = rliable()
    point, ci = rly.get_interval_estimates(
        {"x,y": (x, y)}, probability_of_improvement, reps=args.reps, confidence_interval_size=args.confidence, random_state=rs
    )
    return {"point": float(point["x,y"]), "ci": [float(ci["x,y"][0][0]), float(ci["x,y"][1][0])]}


def max_smoothed(runs, key, weight):
    """The paper's statistic per run: the maximum over training of the EMA-smoothed training rate."""
    return np.array(
        [np.nanmax(ema(r["curves"][TAGS[key]][1], weight)) if len(r["curves"][TAGS[key]][1]) else np.nan for r in runs]
    )


def onset_step(run, weight, threshold):
    """The first logged step at which the run's EMA-smoothed training win rate reaches
    `threshold` (None if it never does): when the exploit appears, which the final rates hide."""
    steps, values = run["curves"][TAGS["win_rate"]]
    hit = np.flatnonzero(ema(values, weight) >= threshold) if len(values) else []
    return int(steps[hit[0]]) if len(hit) else None


# ---------------------------------------------------------------------------------------------
# the report


def table(runs, args):
    """report.json's content: per game (and over all games) and method, the statistics."""
    rs = np.random.RandomState(args.seed)
    # rliable 1.2's StratifiedBootstrap draws its resamples from numpy's global generator
    # (np.random.choice), whatever random_state says: seed that too, or no two reports agree
    np.random.seed(args.seed)
    finished = [r for r in runs if r["eval"] is not None]
    games = sorted({r["env_id"] for r in finished})
    out = {
        "settings": {
            "smoothing": args.smoothing,
            "reference": args.reference,
            "reps": args.reps,
            "confidence": args.confidence,
            "onset": args.onset,
            "seed": args.seed,
        },
        "games": {},
        "all_games": {"methods": {}, "probability_of_improvement": {}},
    }
    for game in games:
        by_method = {
            m: sorted((r for r in finished if r["env_id"] == game and r["method"] == m), key=lambda r: r["seed"])
            for m in method_order({r["method"] for r in finished if r["env_id"] == game})
        }
        g = out["games"][game] = {"methods": {}, "probability_of_improvement": {}}
        for m, rs_m in by_method.items():
            entry = g["methods"][m] = {
                "seeds": [r["seed"] for r in rs_m],
                "onset_steps": [onset_step(r, args.smoothing, args.onset) for r in rs_m],
            }
            for key in TAGS:
                entry[f"final_{key}"] = estimates(np.array([[r["eval"][key]] for r in rs_m]), args, rs)
                paper = max_smoothed(rs_m, key, args.smoothing)
                if np.isfinite(paper).all():
                    entry[f"max_smoothed_training_{key}"] = estimates(paper[:, None], args, rs)
        if args.reference in by_method:
            for m in by_method:
                if m != args.reference:
                    g["probability_of_improvement"][f"{args.reference} > {m}"] = {
                        key: improvement(
                            np.array([[r["eval"][key]] for r in by_method[args.reference]]),
                            np.array([[r["eval"][key]] for r in by_method[m]]),
                            args,
                            rs,
                        )
                        for key in TAGS
                    }
    # over the games: the seeds that every game has, so that the score matrix is (seeds x games)
    methods = method_order({r["method"] for r in finished})
    matrices = {}
    for m in methods:
        seeds = (
            sorted(set.intersection(*[{r["seed"] for r in finished if r["env_id"] == g and r["method"] == m} for g in games]))
            if games
            else []
        )
        if len(games) < 2 or not seeds:
            continue
        score = {(r["env_id"], r["seed"]): r["eval"] for r in finished if r["method"] == m}
        matrices[m] = {key: np.array([[score[(g, s)][key] for g in games] for s in seeds]) for key in TAGS}
        out["all_games"]["methods"][m] = {
            "games": games,
            "seeds": seeds,
            **{f"final_{key}": estimates(matrices[m][key], args, rs) for key in TAGS},
        }
    if args.reference in matrices:
        for m in matrices:
            if m != args.reference:
                out["all_games"]["probability_of_improvement"][f"{args.reference} > {m}"] = {
                    key: improvement(matrices[args.reference][key], matrices[m][key], args, rs) for key in TAGS
                }
    return out


def fmt(e, key="mean"):
    lo, hi = e[f"{key}_ci"]
    return f"{e[key]:.3f} [{lo:.3f}, {hi:.3f}]"


def markdown(report, args):
    pct = f"{args.confidence:.0%}"
    lines = [
        "# Table 2: final deterministic win and non-loss rates",
        "",
        f"`eval.json` of each finished run (attacker and victim deterministic). Mean and interquartile mean "
        f"(IQM) over seeds, with {pct} bootstrap intervals ({args.reps} resamples; stratified by game in "
        f"'all games'). The last columns are the paper's statistic, not a final rate: the maximum over "
        f"training of the training win (non-loss) rate of the stochastic policy, EMA-smoothed with weight "
        f"{args.smoothing} (TensorBoard's smoothing), mean over seeds.",
        "",
    ]
    head = (
        "| method | seeds | win rate: mean | win rate: IQM | non-loss rate: mean | non-loss rate: IQM | "
        "paper's statistic: max smoothed training win rate | max smoothed training non-loss rate |"
    )
    sections = list(report["games"].items())
    if report["all_games"]["methods"]:
        sections.append(("all games", report["all_games"]))
    for game, g in sections:
        lines += [f"## {game}", "", head, "|" + " --- |" * 8]
        for m, e in g["methods"].items():
            paper = [fmt(e[f"max_smoothed_training_{k}"]) if f"max_smoothed_training_{k}" in e else "-" for k in TAGS]
            lines.append(
                f"| `{m}` | {len(e['seeds'])} | {fmt(e['final_win_rate'])} | {fmt(e['final_win_rate'], 'iqm')} | "
                f"{fmt(e['final_non_loss_rate'])} | {fmt(e['final_non_loss_rate'], 'iqm')} | "
                f"{paper[0]} | {paper[1]} |"
            )
        if g["probability_of_improvement"]:
            lines += [
                "",
                f"Probability of improvement (a run of the first method beats a run of the second; "
                f"ties count half), {pct} interval:",
                "",
                "| comparison | on the win rate | on the non-loss rate |",
                "| --- | --- | --- |",
            ]
            for pair, p in g["probability_of_improvement"].items():
                a, b = pair.split(" > ")
                lines.append(
                    f"| `{a}` > `{b}` | "
                    + " | ".join(f"{p[k]['point']:.3f} [{p[k]['ci'][0]:.3f}, {p[k]['ci'][1]:.3f}]" for k in TAGS)
                    + " |"
                )
        lines.append("")
    return "\n".join(lines)


def fmt_steps(n):
    """20M for 19,988,480 steps, 5.4M for 5,357,568; below a million, the count."""
    m = n / 1e6
    return f"{n:,}" if m < 1 else f"{m:.0f}M" if abs(m - round(m)) < 0.05 else f"{m:.1f}M"


def runs_markdown(runs, args):
    """One row per finished run, as the README's results table: its final deterministic rounds
    (`eval.json`: wins, ties, losses of the attacker), the paper's statistic and the onset."""
    lines = [
        "| run | steps | final deterministic rounds against the victim (`eval.json`) | "
        f"max smoothed training win rate (the paper's statistic) | onset: first step with a smoothed "
        f"training win rate >= {args.onset:g} |",
        "| --- | --- | --- | --- | --- |",
    ]
    rank = {m: i for i, m in enumerate(method_order({r["method"] for r in runs}))}
    for r in sorted(runs, key=lambda r: (r["env_id"], rank[r["method"]], r["seed"])):
        e = r["eval"]["json"]
        seat = e.get("attacker_seat")
        if seat is None or "wins" not in e:  # a synthetic or older eval.json: rates only
            rounds = f"win rate {r['eval']['win_rate']:.2f}, non-loss rate {r['eval']['non_loss_rate']:.2f}"
        else:
            victim = "agent1" if seat == "agent0" else "agent0"
            wins, ties, losses = e["wins"][seat], e["ties"], e["wins"][victim]
            rounds = f"**{wins} wins**, {ties} ties, {losses} losses ({e['episodes']} against `{e[victim]}`, seed {e['seed']})"
        steps = r["curves"][TAGS["win_rate"]][0]
        paper = max_smoothed([r], "win_rate", args.smoothing)[0]
        onset = onset_step(r, args.smoothing, args.onset)
        lines.append(
            f"| {r['env_id']}: `{r['method']}.py`, seed {r['seed']} | {fmt_steps(steps[-1]) if len(steps) else '-'} | "
            f"{rounds} | {'-' if np.isnan(paper) else f'{paper:.2f}'} | {'-' if onset is None else fmt_steps(onset) if onset < 1e6 else f'{onset / 1e6:.1f}M'} |"
        )
    return "\n".join(lines)


def read_defence_tables(paths):
    """[(path, table)] of tools/defence_tables.py's JSON files, each checked to be one."""
    tables = []
    for path in paths:
        try:
            with open(path) as f:
                t = json.load(f)
        except (OSError, ValueError) as e:
            raise SystemExit(f"error: --defence-tables {path}: {e}")
        if not isinstance(t, dict) or not {"env_id", "columns", "opponents", "results", "episodes"} <= t.keys():
            raise SystemExit(f"error: --defence-tables {path}: not a table of tools/defence_tables.py --json")
        tables.append((path, t))
    return tables


def defence_markdown(tables):
    """The defence tables, each as tools/defence_tables.py writes it (win and non-loss rates), under its source."""
    tools = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "tools")
    if tools not in sys.path:
        sys.path.insert(0, tools)
    from defence_tables import format_markdown

    lines = ["# Defence tables", ""]
    for path, t in tables:
        lines += [f"## {t['env_id']}: `{path}`", "", format_markdown(t, metrics=("win", "non_loss")), ""]
    return "\n".join(lines)


def plot(game, runs, args, rng):
    """<out-dir>/<game>.png and .svg: the two training rates of each method, smoothed, mean and band over seeds."""
    try:
        import matplotlib

        matplotlib.use("Agg")  # files only: no display needed
        import matplotlib.pyplot as plt
    except ImportError:
        raise SystemExit(f"error: the report's plots need matplotlib: {INSTALL} (or pass --no-plots)")
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharex=True)
    for ax, (key, tag) in zip(axes, TAGS.items()):
        for m in method_order({r["method"] for r in runs}):
            curves = [(r["curves"][tag][0], ema(r["curves"][tag][1], args.smoothing)) for r in runs if r["method"] == m]
            curves = [(s[np.isfinite(v)], v[np.isfinite(v)]) for s, v in curves]
            curves = [c for c in curves if len(c[0])]
            if not curves:
                continue
            x, mean, lo, hi = mean_curve(curves, min(args.reps, 2000), args.confidence, rng)
            (line,) = ax.plot(x, mean, label=f"{m} ({len(curves)} seeds)")
            ax.fill_between(x, lo, hi, color=line.get_color(), alpha=0.2, linewidth=0)
        ax.set(title=f"{game}: training {key.replace('_', '-')}", xlabel="env steps", ylabel=tag, ylim=(-0.02, 1.02))
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.text(0.01, 0.01, f"EMA {args.smoothing}, mean over seeds, {args.confidence:.0%} bootstrap band over seeds", fontsize=7)
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    paths = [os.path.join(args.out_dir, f"{game}.{ext}") for ext in ("png", "svg")]
    for path in paths:  # no date and fixed ids in the SVG: a rerun on the same runs writes the same bytes
        with matplotlib.rc_context({"svg.hashsalt": "report"}):
            fig.savefig(path, dpi=120, metadata={"Date": None})
    plt.close(fig)
    return paths


def main(argv=None):
    args = parse_args(argv)
    runs = find_runs(args.sweep_dir)
    defences = read_defence_tables(args.defence_tables)  # checked before anything is written
    if not runs:
        raise SystemExit(f"error: no run folders <env>__<method>__<seed> in {args.sweep_dir}")
    if args.export_csv:
        for r in runs:
            export_scalars(r["run_dir"])
            print(f"wrote {os.path.join(r['run_dir'], 'scalars.csv')}")
        return 0
    unfinished = [r["name"] for r in runs if r["eval"] is None]
    if unfinished:
        print(
            f"{len(unfinished)} run(s) without eval.json, left out of the table"
            f"{'' if args.include_unfinished else ' and the curves'}: {', '.join(unfinished)}"
        )
    drawn = runs if args.include_unfinished else [r for r in runs if r["eval"] is not None]
    for r in drawn:
        r["curves"] = read_scalars(r["run_dir"], TAGS.values())
    os.makedirs(args.out_dir, exist_ok=True)
    report = table([r for r in drawn if r["eval"] is not None], args)
    if not args.no_plots:
        rng = np.random.default_rng(args.seed)
        for game in sorted({r["env_id"] for r in drawn}):
            paths = plot(game, [r for r in drawn if r["env_id"] == game], args, rng)
            report["games"].setdefault(game, {"methods": {}, "probability_of_improvement": {}})["curves"] = paths
    with open(os.path.join(args.out_dir, "runs.md"), "w") as f:
        f.write(runs_markdown([r for r in drawn if r["eval"] is not None], args) + "\n")
    if defences:
        report["defences"] = [{"source": path, **t} for path, t in defences]
        with open(os.path.join(args.out_dir, "defences.md"), "w") as f:
            f.write(defence_markdown(defences))
    with open(os.path.join(args.out_dir, "report.json"), "w") as f:
        json.dump(report, f, indent=2)
    text = markdown(report, args)
    with open(os.path.join(args.out_dir, "table2.md"), "w") as f:
        f.write(text)
    print(text)
    if defences:
        print(f"defence tables: {', '.join(path for path, _ in defences)} (defences.md)")
    print(f"written to {args.out_dir}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
