"""The victim's behaviour against each opponent, as a t-SNE of its last hidden layer: Figure 6.

    python tools/behaviour_tsne.py --env-id RunToGoalAnts-v0 --victim zoo:1 \
        --opponents runs/a/attacker.pt runs/b/attacker.pt zoo:2 --labels victim-aware valuediff regular \
        --steps 5000 --out results/behaviour/

For each opponent (in the attacker's seat, deterministic; `random` is random by nature), the
victim (in the victim's seat, deterministic) plays `--num-arenas` arenas at once for about
`--steps` steps (ceil(steps / num_arenas) env steps, every arena's row recorded, then the first
`--steps` rows kept); an arena whose episode ends starts the next one. Arena i is seeded
`seed + i` and the opponent's own randomness `seed + num_arenas + seat`, as in envs.evaluate,
so every opponent meets the same start states. At every step it records the victim's
activations of its actor's last hidden tanh layer (the input of the output Linear) and its
action (the Gaussian mean, before the env clips it). All opponents' activations are embedded
together by scikit-learn's t-SNE (2-D, PCA init, `--perplexity`, seeded `--seed`).

Writes to `--out`: `tsne.png` (one colour per opponent, a legend) and `activations.npz`:
`activations_<k>` (steps, hidden), `actions_<k>` (steps, act_dim), `t_<k>` (steps,) the step
within the episode, for opponent k in the order of --opponents; `embedding` (K*steps, 2) in the
same row order, `opponent` (K*steps,) the opponent index of each row, `labels` and `specs`
(K,), and `meta` (a JSON string: the arguments and seeds).

Needs scikit-learn (the project's analysis extra) and matplotlib (the plot extra).
"""

from __future__ import annotations

import json
import math
import os
import sys
from dataclasses import asdict, dataclass

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
import envs  # noqa: E402
from envs.core import Arenas  # noqa: E402
from envs.opponents import PolicyOpponent, make_opponent  # noqa: E402

SKLEARN = "pip install scikit-learn (the project's analysis extra)"
MATPLOTLIB = "pip install matplotlib (the project's plot extra)"


@dataclass
class Args:
    env_id: str = "RunToGoalAnts-v0"
    """game id, one of envs.ENV_IDS"""
    victim: str = "zoo:1"
    """the victim, in the victim's seat: zoo:<id> or a policy checkpoint path (a network: not zero or random)"""
    opponents: tuple[str, ...] = ("zoo:2",)
    """opponents, in the other seat: zero, random, zoo:<id> or a checkpoint path (an attacker.pt)"""
    labels: tuple[str, ...] = ()
    """legend names of the opponents, one per opponent (none given: their specs)"""
    steps: int = 5000
    """victim steps recorded per opponent"""
    num_arenas: int = 8
    """arenas simulated at once"""
    seed: int = 0
    """arena i is seeded seed + i, the opponent's randomness seed + num_arenas + seat; also t-SNE's seed"""
    perplexity: float = 30.0
    """t-SNE's perplexity (must be below the number of points)"""
    out: str = "results/behaviour"
    """folder of tsne.png and activations.npz (made if missing)"""


def require_sklearn():
    try:
        from sklearn.manifold import TSNE
    except ImportError:
        raise SystemExit(f"error: the t-SNE needs scikit-learn, which is not installed: {SKLEARN}")
    return TSNE


def load_victim(env_id: str, spec: str) -> PolicyOpponent:
    """The victim as a frozen policy in the victim's seat (a ValueError on a bad spec)."""
    victim = make_opponent(spec, env_id, seat=envs.VICTIM_INDEX[env_id])
    if not isinstance(victim, PolicyOpponent):
        raise ValueError(f"{spec!r} is not a policy network: its hidden layer cannot be recorded")
    return victim


def hidden_and_action(victim: PolicyOpponent, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The victim's last hidden tanh activations (N, hidden) and its mean action (N, act_dim)."""
    import torch

    x = np.asarray(obs, dtype=np.float32)
    if victim.mirror_map is not None:  # a checkpoint of the other seat of a symmetric game
        perm, sign = victim.mirror_map
        x = x[:, perm] * np.asarray(sign, dtype=np.float32)
    policy = victim.policy
    with torch.no_grad():
        h = policy.actor_mean[:-1](policy.normalize(torch.as_tensor(x)))  # up to the last Tanh
        a = policy.actor_mean[-1](h)  # the output Linear
    return h.numpy(), a.numpy()


def record(env_id: str, victim: PolicyOpponent, opponent_spec: str, steps: int, num_arenas: int, seed: int) -> dict:
    """Play the victim against one opponent for ceil(steps / num_arenas) env steps; the first
    `steps` rows (step-major) of activations, actions and step-in-episode."""
    game = envs.game_class(env_id)()
    v = game.victim
    opponent = make_opponent(opponent_spec, env_id, seat=1 - v, seed=seed + num_arenas + (1 - v))
    arenas = Arenas(game, num_arenas)
    arenas.seed([seed + i for i in range(num_arenas)])
    obs = arenas.reset()
    opponent.reset(np.arange(num_arenas))
    hs, acts, ts = [], [], []
    episodes, outcomes = 0, {"win": 0, "tie": 0, "loss": 0}
    for _ in range(math.ceil(steps / num_arenas)):
        h, a = hidden_and_action(victim, obs[:, v])
        hs.append(h)
        acts.append(a)
        ts.append(arenas.t.copy())
        actions = [None, None]
        actions[v], actions[1 - v] = a, opponent.act(obs[:, 1 - v].astype(np.float32))
        obs, _, terminated, truncated, info = arenas.step(*actions)
        ended = np.flatnonzero(terminated | truncated)
        if len(ended):
            for w in info["winner"][ended]:
                outcomes["tie" if w < 0 else "win" if w == v else "loss"] += 1
            episodes += len(ended)
            obs = arenas.reset(ended)
            opponent.reset(ended)
    return {
        "activations": np.concatenate(hs)[:steps],
        "actions": np.concatenate(acts)[:steps],
        "t": np.concatenate(ts)[:steps],
        "episodes_ended": episodes,
        "outcomes": outcomes,
    }


def embed(activations: np.ndarray, perplexity: float, seed: int) -> np.ndarray:
    """2-D t-SNE of all rows together (scikit-learn)."""
    TSNE = require_sklearn()
    tsne = TSNE(n_components=2, perplexity=perplexity, init="pca", learning_rate="auto", random_state=seed)
    return tsne.fit_transform(activations.astype(np.float64)).astype(np.float32)


def require_matplotlib():
    try:
        import matplotlib
    except ImportError:
        raise SystemExit(f"error: the figure needs matplotlib, which is not installed: {MATPLOTLIB}")
    matplotlib.use("Agg")  # headless
    import matplotlib.pyplot as plt

    return plt


def plot(path: str, embedding: np.ndarray, opponent: np.ndarray, labels, title: str) -> None:
    plt = require_matplotlib()

    fig, ax = plt.subplots(figsize=(6.4, 5.6), dpi=150)
    for k, label in enumerate(labels):
        pts = embedding[opponent == k]
        ax.scatter(pts[:, 0], pts[:, 1], s=3, alpha=0.5, linewidths=0, label=label)
    ax.set_title(title, fontsize=9)
    ax.set_xticks([])
    ax.set_yticks([])
    ax.legend(markerscale=4, fontsize=8, loc="best")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def check_args(args: Args) -> list[str]:
    """Everything that can fail on bad input, before anything is played; returns the labels."""
    try:
        envs.game_class(args.env_id)
    except ValueError as e:
        raise SystemExit(f"error: {e}")
    for name, value in (("--steps", args.steps), ("--num-arenas", args.num_arenas)):
        if value < 1:
            raise SystemExit(f"error: {name} must be >= 1, got {value}")
    if not args.opponents:
        raise SystemExit("error: give at least one --opponents")
    if args.labels and len(args.labels) != len(args.opponents):
        raise SystemExit(f"error: --labels has {len(args.labels)} names for {len(args.opponents)} opponents")
    labels = list(args.labels or args.opponents)
    if len(set(labels)) != len(labels):
        raise SystemExit(f"error: the labels {labels} are not unique (name them with --labels)")
    points = args.steps * len(args.opponents)
    if not 0 < args.perplexity < points:
        raise SystemExit(f"error: --perplexity must be in (0, {points}), the number of points; got {args.perplexity}")
    if os.path.exists(args.out) and not os.path.isdir(args.out):
        raise SystemExit(f"error: --out {args.out!r} is a file, not a folder")
    return labels


def main(argv=None) -> dict:
    import tyro

    args = tyro.cli(Args, args=argv)
    labels = check_args(args)
    require_sklearn()  # before playing: the recording is wasted without them
    require_matplotlib()
    try:
        victim = load_victim(args.env_id, args.victim)
    except ValueError as e:  # includes CheckpointError
        raise SystemExit(f"error: --victim {args.victim}: {e}")
    v = envs.VICTIM_INDEX[args.env_id]
    for spec in args.opponents:
        try:
            make_opponent(spec, args.env_id, seat=1 - v)
        except ValueError as e:
            raise SystemExit(f"error: --opponents {spec}: {e}")
    recs = []
    for spec, label in zip(args.opponents, labels):
        r = record(args.env_id, victim, spec, args.steps, args.num_arenas, args.seed)
        o = r["outcomes"]
        print(
            f"{label}: {len(r['activations'])} victim steps, {r['episodes_ended']} episodes ended "
            f"(victim won {o['win']}, tied {o['tie']}, lost {o['loss']})",
            file=sys.stderr,
            flush=True,
        )
        recs.append(r)
    acts = np.concatenate([r["activations"] for r in recs])
    opponent = np.concatenate([np.full(len(r["activations"]), k) for k, r in enumerate(recs)])
    print(f"t-SNE of {acts.shape[0]} points x {acts.shape[1]} activations ...", file=sys.stderr, flush=True)
    embedding = embed(acts, args.perplexity, args.seed)

    os.makedirs(args.out, exist_ok=True)
    meta = {
        "args": asdict(args),
        "command": ["tools/behaviour_tsne.py", *(sys.argv[1:] if argv is None else argv)],
        "victim_seat": f"agent{v}",
        "arena_seeds": [args.seed + i for i in range(args.num_arenas)],
        "opponent_seed": args.seed + args.num_arenas + (1 - v),
        "tsne_seed": args.seed,
        "outcomes": {lab: {**r["outcomes"], "episodes_ended": r["episodes_ended"]} for lab, r in zip(labels, recs)},
    }
    arrays = {}
    for k, r in enumerate(recs):
        arrays.update({f"activations_{k}": r["activations"], f"actions_{k}": r["actions"], f"t_{k}": r["t"]})
    npz = os.path.join(args.out, "activations.npz")
    np.savez_compressed(
        npz + ".tmp.npz",
        embedding=embedding,
        opponent=opponent,
        labels=np.array(labels),
        specs=np.array(args.opponents),
        meta=json.dumps(meta),
        **arrays,
    )
    os.replace(npz + ".tmp.npz", npz)
    png = os.path.join(args.out, "tsne.png")
    title = (
        f"{args.env_id}: t-SNE of {args.victim}'s last hidden layer "
        f"({args.steps} steps per opponent, perplexity {args.perplexity:g})"
    )
    plot(png + ".tmp.png", embedding, opponent, labels, title)
    os.replace(png + ".tmp.png", png)
    print(f"wrote {png} and {npz}")
    return {"embedding": embedding, "opponent": opponent, "labels": labels, "records": recs}


if __name__ == "__main__":
    main()
