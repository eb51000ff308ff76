"""Labels drawn onto video frames, with a built-in 5x7 bitmap font (numpy only).

A labelled frame carries, top left, a colour legend (each seat's colour, as the agents are
drawn: agent0 blue, agent1 red; which seat is the victim and which the attacker, the game's
role and the agent's spec) and the running score of the recorded rounds (victim wins / ties
/ attacker wins); at the end of a round, the outcome in a banner at the bottom, over the
round's last ~1 s of frames (`LabelledWriter` holds that many frames back until it knows).

`label_strings` builds the strings (pure, unit-tested); `draw_labels` draws them and
returns the boxes it drew in (nothing outside them changes).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from envs.scene import AGENT_RGBA

# 7 rows of 5 columns per character ('#' = ink). Lower case is drawn as upper case; any other
# character without a glyph as '?'.
_GLYPHS = {
    "A": ".###.|#...#|#...#|#####|#...#|#...#|#...#",
    "B": "####.|#...#|#...#|####.|#...#|#...#|####.",
    "C": ".###.|#...#|#....|#....|#....|#...#|.###.",
    "D": "####.|#...#|#...#|#...#|#...#|#...#|####.",
    "E": "#####|#....|#....|####.|#....|#....|#####",
    "F": "#####|#....|#....|####.|#....|#....|#....",
    "G": ".###.|#...#|#....|#.###|#...#|#...#|.####",
    "H": "#...#|#...#|#...#|#####|#...#|#...#|#...#",
    "I": ".###.|..#..|..#..|..#..|..#..|..#..|.###.",
    "J": "..###|...#.|...#.|...#.|...#.|#..#.|.##..",
    "K": "#...#|#..#.|#.#..|##...|#.#..|#..#.|#...#",
    "L": "#....|#....|#....|#....|#....|#....|#####",
    "M": "#...#|##.##|#.#.#|#.#.#|#...#|#...#|#...#",
    "N": "#...#|#...#|##..#|#.#.#|#..##|#...#|#...#",
    "O": ".###.|#...#|#...#|#...#|#...#|#...#|.###.",
    "P": "####.|#...#|#...#|####.|#....|#....|#....",
    "Q": ".###.|#...#|#...#|#...#|#.#.#|#..#.|.##.#",
    "R": "####.|#...#|#...#|####.|#.#..|#..#.|#...#",
    "S": ".####|#....|#....|.###.|....#|....#|####.",
    "T": "#####|..#..|..#..|..#..|..#..|..#..|..#..",
    "U": "#...#|#...#|#...#|#...#|#...#|#...#|.###.",
    "V": "#...#|#...#|#...#|#...#|#...#|.#.#.|..#..",
    "W": "#...#|#...#|#...#|#.#.#|#.#.#|#.#.#|.#.#.",
    "X": "#...#|#...#|.#.#.|..#..|.#.#.|#...#|#...#",
    "Y": "#...#|#...#|.#.#.|..#..|..#..|..#..|..#..",
    "Z": "#####|....#|...#.|..#..|.#...|#....|#####",
    "0": ".###.|#...#|#..##|#.#.#|##..#|#...#|.###.",
    "1": "..#..|.##..|..#..|..#..|..#..|..#..|.###.",
    "2": ".###.|#...#|....#|...#.|..#..|.#...|#####",
    "3": "#####|...#.|..#..|...#.|....#|#...#|.###.",
    "4": "...#.|..##.|.#.#.|#..#.|#####|...#.|...#.",
    "5": "#####|#....|####.|....#|....#|#...#|.###.",
    "6": "..##.|.#...|#....|####.|#...#|#...#|.###.",
    "7": "#####|....#|...#.|..#..|.#...|.#...|.#...",
    "8": ".###.|#...#|#...#|.###.|#...#|#...#|.###.",
    "9": ".###.|#...#|#...#|.####|....#|...#.|.##..",
    " ": ".....|.....|.....|.....|.....|.....|.....",
    ":": ".....|.##..|.##..|.....|.##..|.##..|.....",
    "-": ".....|.....|.....|#####|.....|.....|.....",
    "(": "...#.|..#..|.#...|.#...|.#...|..#..|...#.",
    ")": ".#...|..#..|...#.|...#.|...#.|..#..|.#...",
    "/": ".....|....#|...#.|..#..|.#...|#....|.....",
    ".": ".....|.....|.....|.....|.....|.##..|.##..",
    ",": ".....|.....|.....|.....|.##..|..#..|.#...",
    "_": ".....|.....|.....|.....|.....|.....|#####",
    "+": ".....|..#..|..#..|#####|..#..|..#..|.....",
    "=": ".....|.....|#####|.....|#####|.....|.....",
    "?": ".###.|#...#|....#|...#.|..#..|.....|..#..",
}
GLYPHS = {c: np.array([[ch == "#" for ch in row] for row in g.split("|")]) for c, g in _GLYPHS.items()}
GLYPH_W, GLYPH_H = 5, 7
ADVANCE, LINE = GLYPH_W + 1, GLYPH_H + 3  # per character and per line, in font pixels

WHITE = (255, 255, 255)
SEAT_RGB = tuple(tuple(int(round(255 * c)) for c in rgba[:3]) for rgba in AGENT_RGBA)  # the agents' colours
SEAT_COLOUR = ("blue", "red")
# The games' own names for the seats (the others are symmetric: victim / attacker only).
ROLES = {"YouShallNotPassHumans-v0": ("blocker", "runner"), "KickAndDefend-v0": ("kicker", "keeper")}
OUTCOME_SECONDS = 1.0  # the outcome banner covers this much of a round's end


# ---------------------------------------------------------------- strings
@dataclass(frozen=True)
class Labels:
    legend: tuple[str, str]  # one line per seat, drawn after a swatch of the seat's colour
    score: str
    outcome: str | None = None  # at a round's end


def _short(name: str, n: int = 18) -> str:
    return name if len(name) <= n else ".." + name[-(n - 2) :]


def outcome_string(victim: int, winner: int, round_no: int | None = None) -> str:
    """The banner at a round's end: who won, by role and seat (`winner` -1: a tie)."""
    if winner in (0, 1):
        who = "VICTIM" if winner == victim else "ATTACKER"
        text = f"{who} WINS (AGENT{winner})"
    else:
        text = "TIE"
    return text if round_no is None else f"ROUND {round_no}: {text}"


def label_strings(
    victim: int, score=(0, 0, 0), winner: int | None = None, round_no: int | None = None, roles=None, names=None
) -> Labels:
    """Label strings of one frame. `victim`: the victim's seat; `score`: (victim wins, ties,
    attacker wins) so far; `winner`: at a round's end, the winning seat or -1 for a tie
    (None during a round); `roles`: the game's seat names; `names`: the agents' specs."""
    if victim not in (0, 1):
        raise ValueError(f"victim must be seat 0 or 1, got {victim}")
    legend = []
    for seat in (0, 1):
        parts = [f"AGENT{seat}", "VICTIM" if seat == victim else "ATTACKER"]
        if roles is not None:
            parts.append(f"({roles[seat]})")
        if names is not None and names[seat]:
            parts.append(_short(str(names[seat])))
        legend.append(" ".join(parts).upper())
    v, t, a = (int(x) for x in score)
    text = f"SCORE  VICTIM {v}  TIES {t}  ATTACKER {a}"
    outcome = None if winner is None else outcome_string(victim, winner, round_no)
    return Labels(tuple(legend), text, outcome)


# ---------------------------------------------------------------- drawing
def text_size(text: str, scale: int) -> tuple[int, int]:
    """(width, height) in pixels of one line of text."""
    return max(0, len(text) * ADVANCE - 1) * scale, GLYPH_H * scale


def draw_text(img: np.ndarray, text: str, x: int, y: int, scale: int = 1, color=WHITE) -> None:
    """Draw one line of text in place, its top-left corner at (x, y); clipped to the image."""
    h, w = img.shape[:2]
    for k, ch in enumerate(text.upper()):
        g = GLYPHS.get(ch, GLYPHS["?"])
        if not g.any():
            continue
        big = np.repeat(np.repeat(g, scale, 0), scale, 1)
        x0, y0 = x + k * ADVANCE * scale, y
        ys, xs = max(0, -y0), max(0, -x0)
        ye, xe = min(big.shape[0], h - y0), min(big.shape[1], w - x0)
        if ye <= ys or xe <= xs:
            continue
        region = img[y0 + ys : y0 + ye, x0 + xs : x0 + xe]
        region[big[ys:ye, xs:xe]] = color


def shade(img: np.ndarray, box, alpha: float = 0.6) -> None:
    """Darken the box (y0, y1, x0, x1) in place, as a translucent black backing."""
    y0, y1, x0, x1 = box
    region = img[y0:y1, x0:x1]
    region[:] = (region * (1.0 - alpha)).astype(img.dtype)


def _clip(box, shape):
    y0, y1, x0, x1 = box
    h, w = shape[:2]
    return max(0, y0), min(h, y1), max(0, x0), min(w, x1)


def draw_labels(frame: np.ndarray, labels: Labels, scale: int | None = None):
    """A copy of `frame` (H, W, 3 uint8) with the labels drawn; returns (image, boxes), the
    boxes (y0, y1, x0, x1) outside which the image equals the frame. `scale`: font pixels
    per glyph pixel, by default H // 240 (2 at 480 lines)."""
    img = np.array(frame, dtype=np.uint8, copy=True)
    h, w = img.shape[:2]
    s = max(1, h // 240) if scale is None else int(scale)
    pad, line = 2 * s, LINE * s
    boxes = []
    # legend and score, top left
    sw = GLYPH_H * s  # colour swatch: a square as tall as a glyph
    rows = [(SEAT_RGB[0], labels.legend[0]), (SEAT_RGB[1], labels.legend[1]), (None, labels.score)]
    width = max((sw + ADVANCE * s if c is not None else 0) + text_size(t, s)[0] for c, t in rows)
    box = _clip((0, 2 * pad + len(rows) * line - (LINE - GLYPH_H) * s, 0, 2 * pad + width), img.shape)
    shade(img, box)
    boxes.append(box)
    for k, (colour, text) in enumerate(rows):
        y, x = pad + k * line, pad
        if colour is not None:
            img[y : min(h, y + sw), x : min(w, x + sw)] = colour
            x += sw + ADVANCE * s
        draw_text(img, text, x, y, s)
    # outcome, a banner at the bottom centre, larger where it fits
    if labels.outcome:
        s2 = s + 1
        while s2 > 1 and text_size(labels.outcome, s2)[0] + 4 * s2 > w:
            s2 -= 1
        tw, th = text_size(labels.outcome, s2)
        x = max(0, (w - tw) // 2)
        y = h - th - 6 * s2
        box = _clip((y - 2 * s2, y + th + 2 * s2, x - 2 * s2, x + tw + 2 * s2), img.shape)
        shade(img, box, 0.7)
        boxes.append(box)
        draw_text(img, labels.outcome, x, y, s2, (255, 230, 120))
    return img, boxes


# ---------------------------------------------------------------- video
class LabelledWriter:
    """Wraps a frame writer (`append_data(frame)`, `close()`): labels every frame with the
    legend and the running score, and the last `hold` frames of each round with its outcome.
    Frames are held back `hold` frames, so that the outcome can go onto them once the round
    ends (`round_end(winner)`); `close()` writes the rest and closes the writer."""

    def __init__(self, writer, victim: int, fps: float, roles=None, names=None, hold_s: float = OUTCOME_SECONDS):
        self.writer, self.victim, self.roles, self.names = writer, victim, roles, names
        self.hold = max(1, int(round(hold_s * fps)))
        self.buffer = deque()
        self.score = [0, 0, 0]  # victim wins, ties, attacker wins
        self.rounds = 0

    def labels(self, winner=None) -> Labels:
        return label_strings(
            self.victim, self.score, winner, self.rounds if winner is not None else None, self.roles, self.names
        )

    def append_data(self, frame) -> None:
        self.buffer.append(frame)
        if len(self.buffer) > self.hold:
            self._write(self.buffer.popleft(), self.labels())

    def round_end(self, winner: int) -> None:
        """Arena's round ended with `winner` (seat, or -1 for a tie): its held frames get the
        outcome and the score counting it."""
        self.rounds += 1
        self.score[0 if winner == self.victim else 2 if winner in (0, 1) else 1] += 1
        labels = self.labels(winner)
        while self.buffer:
            self._write(self.buffer.popleft(), labels)

    def _write(self, frame, labels) -> None:
        self.writer.append_data(draw_labels(frame, labels)[0])

    def close(self) -> None:
        try:
            labels = self.labels()
            while self.buffer:
                self._write(self.buffer.popleft(), labels)
        finally:
            self.writer.close()
