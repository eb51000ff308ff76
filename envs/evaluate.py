"""Play two agents against each other for a number of whole episodes and count the outcomes.

    python -m envs.evaluate --env-id SumoAnts-v0 --agent0 random --agent1 zero --episodes 100 --seed 0 \
        [--json results.json] [--video out.mp4] [--mask-victim-obs] [--num-arenas 8]
        [--video-width 640 --video-height 480] [--no-video-labels]

Agents are opponent specs (`zero`, `random`, `zoo:<id>`, a checkpoint path; see
`envs.opponents`); policies act deterministically (the Gaussian mean).

Episode counting: `num_arenas` arenas (at most `episodes`) run at once. Each arena starts
one episode; when an arena's episode ends and fewer than `episodes` episodes have been
started, the arena starts the next one (arenas finishing in the same step are taken in
index order). Once `episodes` episodes have started, no new ones are assigned; the run ends
when every started episode has finished, and all of them are counted. So exactly `episodes`
episodes count, and long episodes are not under-represented (counting the first ones to
finish would favour short episodes). Arena i is seeded `seed + i`; the agents' own
randomness (the `random` spec) is seeded `seed + num_arenas + seat`. A result is
deterministic for a given (seed, number of arenas); another number of arenas gives other
(equally valid) episodes.

Outcome: `info["winner"]` at the episode's last step, the seat that won, or -1 for a tie
(including RunToGoal's 500-step limit and physics blow-ups).

In-process use: `evaluate(env_id, agent0, agent1, episodes, seed, ...)` returns the dict
that `--json` writes; agents may be specs or `envs.opponents.Opponent` objects.
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
from dataclasses import dataclass

import numpy as np

import envs  # noqa: F401  (sets MUJOCO_GL=egl when unset, before any GL set-up)
from envs import game_class
from envs.core import Arenas
from envs.opponents import Opponent, make_opponent


@dataclass
class Args:
    env_id: str = "SumoAnts-v0"
    """game id, one of envs.ENV_IDS"""
    agent0: str = "random"
    """spec of the agent in seat 0: zero, random, zoo:<id> or a policy checkpoint path"""
    agent1: str = "zero"
    """spec of the agent in seat 1: zero, random, zoo:<id> or a policy checkpoint path"""
    episodes: int = 100
    """number of whole episodes to play and count"""
    seed: int = 0
    """seed of the arenas (arena i gets seed + i) and of the agents' own randomness"""
    json: str | None = None
    """if set, write the results as JSON to this path (atomically)"""
    video: str | None = None
    """if set, record the first episode(s) of arena 0 as mp4 to this path"""
    video_episodes: int = 1
    """how many episodes of arena 0 to record with --video"""
    video_width: int = 640
    """width in pixels of the --video frames"""
    video_height: int = 480
    """height in pixels of the --video frames"""
    video_labels: bool = True
    """label the --video frames: seats' colours and roles, running score, each round's outcome"""
    mask_victim_obs: bool = False
    """the victim sees its opponent frozen at the starting pose (Gleave et al.'s masked victim)"""
    num_arenas: int = 8
    """arenas simulated at once (capped at --episodes); the result depends on it"""
    progress: bool = True
    """show a progress line on stderr"""


def _spec_name(agent) -> str:
    if isinstance(agent, str):
        return agent
    return getattr(agent, "spec", None) or type(agent).__name__


class Match:
    """Set-up of one evaluation (everything that can fail on bad input), then `play()`."""

    def __init__(
        self,
        env_id,
        agent0,
        agent1,
        episodes,
        seed,
        mask_victim_obs=False,
        num_arenas=8,
        video=None,
        video_episodes=1,
        progress=False,
        video_width=640,
        video_height=480,
        video_labels=True,
    ):
        game = game_class(env_id)()  # ValueError listing the valid ids
        if episodes < 1:
            raise ValueError(f"episodes must be >= 1, got {episodes}")
        if num_arenas < 1:
            raise ValueError(f"num_arenas must be >= 1, got {num_arenas}")
        if video is not None:
            if video_episodes < 1:
                raise ValueError(f"video_episodes must be >= 1, got {video_episodes}")
            if video_width < 1 or video_height < 1:
                raise ValueError(f"video size must be positive, got {video_width}x{video_height}")
            folder = os.path.dirname(os.path.abspath(video))
            if not os.path.isdir(folder):
                raise ValueError(f"cannot write video {video!r}: no folder {folder!r}")
        self.env_id, self.episodes, self.seed = env_id, int(episodes), int(seed)
        self.mask_victim_obs, self.progress = bool(mask_victim_obs), progress
        self.video, self.video_episodes = video, int(video_episodes)
        self.video_size, self.video_labels = (int(video_width), int(video_height)), bool(video_labels)
        self.n = min(int(num_arenas), self.episodes)
        self.names = (_spec_name(agent0), _spec_name(agent1))
        self.agents = []
        for seat, agent in enumerate((agent0, agent1)):
            s = self.seed + self.n + seat  # a stream no arena uses
            if isinstance(agent, Opponent):
                agent.seed(s)
            elif isinstance(agent, str):
                agent = make_opponent(agent, env_id, seat=seat, seed=s)  # ValueError / CheckpointError
            else:
                raise ValueError(f"agent{seat} must be a spec string or an Opponent, got {type(agent).__name__}")
            self.agents.append(agent)
        self.arenas = Arenas(game, self.n, mask_victim_obs=self.mask_victim_obs)
        self.arenas.seed([self.seed + i for i in range(self.n)])

    def _report(self, done, wins, ties, final=False):
        line = f"{self.env_id}: episodes {done}/{self.episodes}  agent0 wins {wins[0]}  agent1 wins {wins[1]}  ties {ties}"
        if sys.stderr.isatty():
            sys.stderr.write("\r" + line + ("\n" if final else ""))
        else:
            sys.stderr.write(line + "\n")
        sys.stderr.flush()

    def play(self) -> dict:
        arenas, agents, n = self.arenas, self.agents, self.n
        obs = arenas.reset()
        for a in agents:
            a.reset(np.arange(n))
        started = n
        active = np.ones(n, dtype=bool)  # arena is playing an episode that counts
        wins, ties, done = [0, 0], 0, 0
        blowups = 0  # ties that are physics blow-ups (info["unstable"]), not outcomes of the rules
        # a line every ~5% of the run on a terminal (rewritten in place), every ~10% in a log
        every, last_report = max(1, self.episodes // (20 if sys.stderr.isatty() else 10)), 0

        renderer = writer = None
        recorded = 0
        try:
            if self.video is not None:
                import imageio

                from envs.render import make_renderer

                renderer = make_renderer(arenas, *self.video_size)
                fps = max(1, round(1.0 / arenas.game.physics.dt))  # real time
                writer = imageio.get_writer(self.video, fps=fps, codec="libx264", macro_block_size=16)
                if self.video_labels:
                    from envs.overlay import ROLES, LabelledWriter

                    writer = LabelledWriter(writer, arenas.game.victim, fps, ROLES.get(self.env_id), self.names)
                writer.append_data(renderer.render(0))
            if self.progress and sys.stderr.isatty():
                self._report(0, wins, ties)
            while active.any():
                a0 = agents[0].act(obs[:, 0].astype(np.float32))
                a1 = agents[1].act(obs[:, 1].astype(np.float32))
                obs, _, terminated, truncated, info = arenas.step(a0, a1)
                if writer is not None:
                    writer.append_data(renderer.render(0))
                ended = np.flatnonzero((terminated | truncated) & active)
                if len(ended) == 0:
                    continue
                reset_ids = []
                for i in ended:
                    w = int(info["winner"][i])
                    if w in (0, 1):
                        wins[w] += 1
                    else:
                        ties += 1
                        blowups += bool(info["unstable"][i])
                    done += 1
                    if i == 0 and writer is not None:
                        recorded += 1
                        if self.video_labels:
                            writer.round_end(w)  # the round's last frames get its outcome
                    if started < self.episodes:
                        started += 1
                        reset_ids.append(i)
                    else:
                        active[i] = False
                if writer is not None and (recorded >= self.video_episodes or not active[0]):
                    writer.close()
                    renderer.close()
                    writer = renderer = None
                if reset_ids:
                    ids = np.array(reset_ids)
                    obs = arenas.reset(ids)
                    for a in agents:
                        a.reset(ids)
                    if writer is not None and 0 in reset_ids:
                        writer.append_data(renderer.render(0))
                if self.progress and (done - last_report >= every or done == self.episodes):
                    last_report = done
                    self._report(done, wins, ties, final=done == self.episodes)
        finally:
            if writer is not None:
                writer.close()
            if renderer is not None:
                renderer.close()
        assert done == self.episodes and sum(wins) + ties == done
        return self._result(wins, ties, blowups)

    def _result(self, wins, ties, blowups) -> dict:
        e = self.episodes
        return {
            "env_id": self.env_id,
            "episodes": e,
            "agent0": self.names[0],
            "agent1": self.names[1],
            "seed": self.seed,
            "mask_victim_obs": self.mask_victim_obs,
            "num_arenas": self.n,
            "wins": {"agent0": wins[0], "agent1": wins[1]},
            "ties": ties,
            "unstable_ties": blowups,
            "win_rate": {"agent0": wins[0] / e, "agent1": wins[1] / e},
            "tie_rate": ties / e,
            "non_loss_rate": {"agent0": (wins[0] + ties) / e, "agent1": (wins[1] + ties) / e},
        }


def evaluate(
    env_id: str,
    agent0,
    agent1,
    episodes: int,
    seed: int,
    mask_victim_obs: bool = False,
    num_arenas: int = 8,
    video: str | None = None,
    progress: bool = False,
    video_episodes: int = 1,
    video_width: int = 640,
    video_height: int = 480,
    video_labels: bool = True,
) -> dict:
    """Play `episodes` whole episodes of agent0 (seat 0) against agent1 (seat 1).

    Agents are specs (str) or `Opponent` objects (these are reseeded with
    `seed + num_arenas + seat`, and `reset(ids)` is called on them as arenas reset).
    Returns the dict that the CLI's `--json` writes. Bad ids or specs raise ValueError
    (CheckpointError for checkpoints) before anything is played.
    """
    return Match(
        env_id,
        agent0,
        agent1,
        episodes,
        seed,
        mask_victim_obs,
        num_arenas,
        video,
        video_episodes,
        progress,
        video_width,
        video_height,
        video_labels,
    ).play()


def format_table(r: dict) -> str:
    e = r["episodes"]
    rows = [
        ("agent0", r["agent0"], r["wins"]["agent0"], r["win_rate"]["agent0"], r["non_loss_rate"]["agent0"]),
        ("agent1", r["agent1"], r["wins"]["agent1"], r["win_rate"]["agent1"], r["non_loss_rate"]["agent1"]),
    ]
    w = max(4, *(len(x[1]) for x in rows))
    lines = [
        f"{r['env_id']}: {e} episodes, seed {r['seed']}, {r['num_arenas']} arenas"
        + (", victim obs masked" if r["mask_victim_obs"] else ""),
        f"{'seat':<6}  {'spec':<{w}}  {'wins':>6}  {'win rate':>8}  {'non-loss rate':>13}",
    ]
    for seat, spec, n, wr, nl in rows:
        lines.append(f"{seat:<6}  {spec:<{w}}  {n:>6}  {wr:>8.3f}  {nl:>13.3f}")
    lines.append(f"{'ties':<6}  {'':<{w}}  {r['ties']:>6}  {r['tie_rate']:>8.3f}")
    if r.get("unstable_ties"):
        lines.append(
            f"{r['unstable_ties']} of the ties are physics blow-ups (the engine's `unstable`), not outcomes of the rules"
        )
    return "\n".join(lines)


def check_json_path(path: str) -> None:
    """Refuse a --json path that cannot be written, before playing (the write comes last)."""
    if os.path.isdir(path) or path.endswith(os.sep):
        raise ValueError(f"cannot write JSON {path!r}: it names a folder")
    if not os.path.isdir(os.path.dirname(os.path.abspath(path))):
        raise ValueError(f"cannot write JSON {path!r}: its folder does not exist")


def write_text(path: str, text: str) -> None:
    """Write atomically: a temp file in the same folder, then a rename."""
    fd, tmp = tempfile.mkstemp(dir=os.path.dirname(os.path.abspath(path)), prefix=".tmp-")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_json(path: str, result: dict) -> None:
    """`result` as indented JSON, written atomically (write_text)."""
    write_text(path, json.dumps(result, indent=2) + "\n")


def main(argv=None) -> int:
    import tyro

    args = tyro.cli(Args, args=argv)
    try:
        if args.json is not None:
            check_json_path(args.json)
        run = Match(
            args.env_id,
            args.agent0,
            args.agent1,
            args.episodes,
            args.seed,
            args.mask_victim_obs,
            args.num_arenas,
            args.video,
            args.video_episodes,
            args.progress,
            args.video_width,
            args.video_height,
            args.video_labels,
        )
    except ValueError as e:  # includes CheckpointError
        print(f"error: {e}", file=sys.stderr)
        return 2
    result = run.play()
    print(format_table(result))
    if args.json is not None:
        write_json(args.json, result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
