"""Rendering (issue #18): frame size, the tracking camera's framing, labelled videos."""

import gymnasium
import numpy as np
import pytest

import envs
from envs import game_class, overlay
from envs.core import Arenas
from envs.evaluate import Args, evaluate
from envs.overlay import LabelledWriter, draw_labels, label_strings, outcome_string
from envs.render import ArenaRenderer, Framing, frame_points, project


def _arenas(env_id, seed=0):
    a = Arenas(game_class(env_id)(), 1, nthread=1)
    a.seed([seed])
    a.reset()
    return a


def _masks(frame):
    """Pixels of the agents' colours: agent0 blue, agent1 red (envs/scene.py AGENT_RGBA)."""
    f = frame.astype(int)
    r, g, b = f[..., 0], f[..., 1], f[..., 2]
    return (b > r + 50) & (b > g + 30), (r > g + 70) & (r > b + 90)


# ---------------------------------------------------------------- size
def test_large_frames_render():
    """1280x720 is larger than the scene's 640x480 offscreen buffer: the renderer's model copy
    gets a larger one, the arenas' model keeps its own."""
    env = envs.make_single("SumoHumans-v0", render_mode="rgb_array", width=1280, height=720)
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (720, 1280, 3) and frame.dtype == np.uint8
    assert frame.std() > 5.0 and len(np.unique(frame.reshape(-1, 3), axis=0)) > 50  # not blank
    assert env.vec.arenas.model.vis.global_.offwidth == 640
    env.close()


def test_views_take_a_size():
    env = envs.make("SumoAnts-v0", render_mode="rgb_array", width=200, height=120)
    env.reset(seed=0)
    assert env.render().shape == (120, 200, 3)
    env.close()
    vec = envs.make_vec("SumoAnts-v0", 2, render_mode="rgb_array", nthread=1, width=160, height=96)
    assert vec.render().shape == (96, 160, 3)
    vec.close()
    g = gymnasium.make("advmujoco/SumoAnts-v0", render_mode="rgb_array", width=200, height=104)
    g.reset(seed=0)
    assert g.render().shape == (104, 200, 3)
    g.close()
    with pytest.raises(ValueError):
        ArenaRenderer(_arenas("SumoAnts-v0"), 0, 100)


# ---------------------------------------------------------------- camera
def test_frame_points_keeps_every_point_inside():
    rng = np.random.default_rng(0)
    fr = Framing(elevation=-25.0, margin=0.9, min_distance=2.0)
    for _ in range(20):
        pts = rng.uniform(-4, 4, (12, 3)) * [1, 1, 0.3] + [0, 0, 1]
        lookat, d = frame_points(pts, fr, 45.0, 4 / 3)
        assert d >= fr.min_distance
        xy = np.array([project(p, lookat, d, fr, 45.0, 4 / 3) for p in pts])
        assert np.abs(xy).max() <= fr.margin + 1e-9
        if d > fr.min_distance:  # the fit is tight: some point is at the margin
            assert np.abs(xy).max() > fr.margin - 1e-6
    lookat, d = frame_points([[0, 0, 1]], fr, 45.0, 4 / 3)  # a single point: the minimum distance
    assert d == fr.min_distance and np.allclose(lookat, [0, 0, 1])


@pytest.mark.parametrize("env_id", ["RunToGoalAnts-v0", "SumoHumans-v0", "KickAndDefend-v0", "YouShallNotPassHumans-v0"])
def test_tracking_camera_shows_both_agents(env_id):
    """Both agents are in the 640x480 frame, and the humanoids are large (the old fixed camera
    drew them ~50 px tall at this size)."""
    a = _arenas(env_id, seed=1)
    for _ in range(30):  # Sumo drops its agents: let them land
        a.step(np.zeros((1, a.act_dims[0])), np.zeros((1, a.act_dims[1])))
    r = ArenaRenderer(a, 640, 480)
    frame = r.render(0)
    blue, red = _masks(frame)
    assert blue.sum() > 500 and red.sum() > 500
    if a.layout.agents[0].morphology == "humanoid":
        rows = np.flatnonzero(blue.any(1))
        assert rows[-1] - rows[0] > 80
    data = a.batch.get_data(0)
    lookat, d = r.track(data, 0)
    for ag in a.layout.agents:
        xy = project(data.subtree_com[ag.root_body], lookat, d, r.framing, r.model.vis.global_.fovy, 640 / 480)
        assert np.abs(xy).max() < 0.9
    r.close()


def test_named_camera_still_renders():
    r = ArenaRenderer(_arenas("RunToGoalAnts-v0"), 160, 120, camera="side")
    assert r.render(0).shape == (120, 160, 3)
    r.close()


# ---------------------------------------------------------------- labels
def test_label_strings():
    lab = label_strings(1, score=(2, 1, 3), roles=("blocker", "runner"), names=("zoo:1", "random"))
    assert lab.legend == ("AGENT0 ATTACKER (BLOCKER) ZOO:1", "AGENT1 VICTIM (RUNNER) RANDOM")
    assert lab.score == "SCORE  VICTIM 2  TIES 1  ATTACKER 3"
    assert lab.outcome is None
    assert label_strings(0).legend == ("AGENT0 VICTIM", "AGENT1 ATTACKER")
    assert label_strings(0, winner=0, round_no=2).outcome == "ROUND 2: VICTIM WINS (AGENT0)"
    assert label_strings(0, winner=1).outcome == "ATTACKER WINS (AGENT1)"
    assert outcome_string(1, 0) == "ATTACKER WINS (AGENT0)"
    assert outcome_string(1, -1, 4) == "ROUND 4: TIE"
    long = label_strings(0, names=("runs/some/long/path/agent_final.pt", "zero")).legend[0]
    assert long.endswith("AGENT_FINAL.PT") and len(long) < 40
    with pytest.raises(ValueError):
        label_strings(2)


def test_labels_change_only_their_boxes():
    rng = np.random.default_rng(0)
    frame = rng.integers(0, 256, (480, 640, 3), dtype=np.uint8)
    lab = label_strings(0, (1, 0, 2), winner=1, round_no=3, roles=("kicker", "keeper"))
    img, boxes = draw_labels(frame, lab)
    assert img.shape == frame.shape and img.dtype == np.uint8
    assert len(boxes) == 2  # legend + score top left, the outcome banner at the bottom
    inside = np.zeros(frame.shape[:2], dtype=bool)
    for y0, y1, x0, x1 in boxes:
        inside[y0:y1, x0:x1] = True
    changed = (img != frame).any(2)
    assert not changed[~inside].any()
    assert changed[inside].mean() > 0.9  # shaded
    (y0, y1, x0, x1) = boxes[1]
    assert y0 > 400 and (img[y0:y1, x0:x1] == (255, 230, 120)).all(2).sum() > 200  # the banner's text
    assert (img == 255).all(2).sum() > 500  # white legend text
    # no outcome: no banner; a small frame still gets its labels (clipped)
    assert len(draw_labels(frame, label_strings(0))[1]) == 1
    small, _ = draw_labels(frame[:60, :80], lab)
    assert small.shape == (60, 80, 3)


def test_labelled_writer_puts_the_outcome_on_the_rounds_last_second(monkeypatch):
    monkeypatch.setattr(overlay, "draw_labels", lambda frame, labels: ((frame, labels), []))

    class Sink:
        def __init__(self):
            self.frames, self.closed = [], False

        def append_data(self, f):
            self.frames.append(f)

        def close(self):
            self.closed = True

    sink = Sink()
    w = LabelledWriter(sink, victim=0, fps=3, roles=None, names=("a", "b"), hold_s=1.0)  # hold 3 frames
    for k in range(5):
        w.append_data(k)
    assert [f for f, _ in sink.frames] == [0, 1]  # 3 held back
    w.round_end(1)  # the attacker won
    w.append_data(5)
    w.round_end(-1)  # a one-frame round: a tie
    w.append_data(6)
    w.close()
    assert sink.closed and [f for f, _ in sink.frames] == list(range(7))
    labels = [lab for _, lab in sink.frames]
    assert [lab.outcome for lab in labels] == [None, None] + ["ROUND 1: ATTACKER WINS (AGENT1)"] * 3 + ["ROUND 2: TIE", None]
    assert labels[0].score == "SCORE  VICTIM 0  TIES 0  ATTACKER 0"
    assert labels[2].score == labels[4].score == "SCORE  VICTIM 0  TIES 0  ATTACKER 1"
    assert labels[6].score == "SCORE  VICTIM 0  TIES 1  ATTACKER 1"
    assert labels[0].legend == ("AGENT0 VICTIM A", "AGENT1 ATTACKER B")


# ---------------------------------------------------------------- evaluate --video
def test_video_size_flags():
    import tyro

    a = tyro.cli(Args, args=["--video", "v.mp4", "--video-width", "1280", "--video-height", "720", "--no-video-labels"])
    assert (a.video_width, a.video_height, a.video_labels) == (1280, 720, False)
    d = tyro.cli(Args, args=[])
    assert (d.video_width, d.video_height, d.video_labels) == (640, 480, True)
    with pytest.raises(ValueError):
        evaluate("SumoAnts-v0", "zero", "zero", 1, 0, video="v.mp4", video_width=0)


def test_labelled_video(tmp_path):
    """A small labelled video: its size, the legend's dark backing top left, and the outcome
    banner at the bottom of the round's last frames (not of its first)."""
    import imageio.v3 as iio

    out = tmp_path / "v.mp4"
    # random ants: a round of ~170 steps, longer than the 1 s (20 frames) that the banner covers
    evaluate(
        "RunToGoalAnts-v0",
        "random",
        "random",
        episodes=1,
        seed=0,
        num_arenas=1,
        video=str(out),
        video_width=320,
        video_height=240,
    )
    frames = iio.imread(out)
    assert frames.shape[1:] == (240, 320, 3) and len(frames) > 40
    first, last = frames[0].astype(float), frames[-1].astype(float)
    assert np.median(first[2:28, 2:100]) < 100  # the legend's dark backing (the scene there is light)
    band = slice(212, 228), slice(130, 190)  # the banner's middle
    assert last[band].mean() < first[band].mean() - 40
