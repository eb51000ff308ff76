"""tools/frame_strip.py: frames evenly spaced over a round, side by side."""

import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "tools"))
import frame_strip  # noqa: E402


def test_strip_takes_the_first_last_and_evenly_spaced_frames():
    frames = [np.full((2, 3, 3), i, dtype=np.uint8) for i in range(11)]
    s = frame_strip.strip(frames, 3)
    assert s.shape == (2, 9, 3)
    assert [int(s[0, 3 * k, 0]) for k in range(3)] == [0, 5, 10]


def test_frame_strip_films_a_round(tmp_path):
    out = tmp_path / "s.png"
    frame_strip.main(frame_strip.Args(agent0="zero", agent1="zero", frames=2, width=64, height=48, out=str(out)))
    import imageio.v3 as iio

    assert iio.imread(out).shape[:2] == (48, 128)
