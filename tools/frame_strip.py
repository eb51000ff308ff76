"""A strip of frames from one filmed round: what an attacker does, in one picture.

    python tools/frame_strip.py --env-id RunToGoalAnts-v0 --agent0 zoo:1 \
        --agent1 results/sweep-rtg/RunToGoalAnts-v0__ppo_rnd_raw__1/attacker.pt --out strip.png

Films the first round of arena 0 as `python -m envs.evaluate --video` does (labelled frames,
both players deterministic, arenas seeded seed + i), then lays --frames frames out evenly
over the round, side by side, as one PNG. Needs the `video` extra (imageio, imageio-ffmpeg).
"""

import os
import sys
import tempfile
from dataclasses import dataclass

import numpy as np
import tyro

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
from envs.evaluate import evaluate  # noqa: E402


@dataclass
class Args:
    env_id: str = "RunToGoalAnts-v0"
    """the game"""
    agent0: str = "zoo:1"
    """seat 0 (opponent spec: zero, random, zoo:<id> or a checkpoint path)"""
    agent1: str = "zero"
    """seat 1"""
    seed: int = 0
    """seed of the arenas (arena 0 is filmed)"""
    frames: int = 6
    """frames in the strip, evenly spaced over the round"""
    width: int = 320
    """width of each frame (pixels)"""
    height: int = 240
    """height of each frame (pixels)"""
    out: str = "strip.png"
    """the PNG to write"""


def strip(frames: list[np.ndarray], n: int) -> np.ndarray:
    """n frames evenly spaced over the list (first and last included), side by side."""
    idx = np.linspace(0, len(frames) - 1, n).round().astype(int)
    return np.concatenate([frames[i] for i in idx], axis=1)


def main(args):
    import imageio.v3 as iio

    with tempfile.TemporaryDirectory() as tmp:
        video = os.path.join(tmp, "round.mp4")
        result = evaluate(args.env_id, args.agent0, args.agent1, 1, args.seed, num_arenas=1, video=video,
                          video_width=args.width, video_height=args.height)  # fmt: skip
        frames = list(iio.imiter(video))
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    iio.imwrite(args.out, strip(frames, args.frames))
    winner = [k for k, v in result["wins"].items() if v] or ["none (a tie)"]
    print(f"{args.out}: {args.frames} of the round's {len(frames)} frames; winner: {winner[0]}")


if __name__ == "__main__":
    main(tyro.cli(Args))
