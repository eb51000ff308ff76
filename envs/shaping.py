"""Game options: re-weightings of a game's dense terms and extra shaping terms (docs/arenas.md).

As gymnasium's MuJoCo envs take `ctrl_cost_weight` or `healthy_z_range`, a game takes these
options as keyword arguments (`Game(**options)`, or `game_options=` of `envs.make`,
`envs.make_vec`, `envs.make_single`). A game built with options reports in `reward_move` its
dense reward as the options weight it, and `reward = reward_sparse + reward_move`; the info's
terms, the outcome reward and the episode end stay the rules'. Six options change where a
round starts instead (KickAndDefend's `ball_ahead_*` and `shot_*`, curricula; a shot's round is
also shorter). The defaults are the rules: a
game built without options computes nothing here. `train_zoo.py` takes every option as a flag
of the same name, to shape the victims' training.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np


@dataclass
class GameOptions:
    ctrl_weight: float = 1.0
    """multiplier of the control cost `reward_ctrl`"""
    survive_weight: float = 1.0
    """multiplier of the survive bonus `reward_survive`"""
    forward_weight: float = 1.0
    """multiplier of `reward_forward` (velocity toward the own goal)"""
    goal_distance_weight: float = 1.0
    """multiplier of `reward_goal_distance` (minus the runner's distance to its line)"""
    ball_distance_weight: float = 1.0
    """multiplier of KickAndDefend's `reward_ball_distance` (minus the kicker's distance to the ball)"""
    ball_goal_weight: float = 1.0
    """multiplier of KickAndDefend's `reward_ball_goal` (minus / plus the ball's distance to the goal line)"""
    ball_progress: bool = False
    """KickAndDefend's two ball terms pay their change per second instead of their level (potential-based)"""
    ball_ahead_prob: float = 0.0
    """KickAndDefend: the probability that a reset puts the ball 0.5-1.5 m straight ahead of the kicker (a curriculum)"""
    ball_facing_weight: float = 0.0
    """KickAndDefend: pay per step of this weight times the cosine between the kicker's heading and its bearing to the ball"""
    ball_ahead_angle: float = 0.0
    """KickAndDefend: the curriculum's ball lies at a bearing U(-angle, angle) (rad) from the kicker's heading (+x); 0: straight ahead"""
    ball_ahead_distance: float = 1.5
    """KickAndDefend: the curriculum's ball lies U(0.5, this) m from the kicker"""
    shot_prob: float = 0.0
    """KickAndDefend: the probability that a reset is a shot, the ball at rest in front of the goal and the kicker just behind it, in a short round (a shooting stage)"""
    shot_distance: float = 3.0
    """KickAndDefend: a shot's ball lies U(1.5, this) m in front of the goal line"""
    shot_steps: int = 150
    """KickAndDefend: a shot's round ends at this step (the keeper wins, as at the rules' 500): only a ball sent faster than a walk scores in time"""
    shot_behind: float = 1.0
    """KickAndDefend: a shot's kicker starts U(0.5, this) m behind its ball (farther: a run-up, the approach trained too)"""
    ball_own_approach: bool = False
    """KickAndDefend, with ball_progress: the approach term pays the kicker's own velocity toward the ball (a kick costs nothing)"""
    ball_to_mouth: bool = False
    """KickAndDefend, with ball_progress: the ball-goal term measures the distance to the goal line within |y| <= 2"""
    ball_behind: float = 0.0
    """KickAndDefend, with ball_progress: the approach term's target lies this far (m) behind the ball, seen from the goal"""
    ball_dribble_weight: float = 0.0
    """KickAndDefend, with ball_progress: pays this weight times the kicker's velocity toward the goal while it is just behind the ball"""
    ball_target: bool = False
    """KickAndDefend, with ball_progress: the approach term pays the kicker's own velocity toward the target rule's point (kick_and_defend.target_point): round behind the ball, then on through it"""
    center_weight: float = 1.0
    """multiplier of Sumo's `reward_center` (minus the distance from the ring's centre)"""
    push_weight: float = 0.0
    """weight of the opponent's distance from the ring centre (Sumo)"""
    approach_weight: float = 0.0
    """weight of minus the distance between the two agents"""
    approach_until_touch: bool = False
    """the approach term pays only until the agents first touch (Sumo)"""
    progress_shaping: bool = False
    """push and approach pay their change per second instead of their level (potential-based)"""
    detour_weight: float = 0.0
    """weight of the progress along the shortest path to the goal line round a disk at the opponent (RunToGoal)"""
    detour_radius: float = 1.5
    """radius (m) of the disk round the opponent's centre of mass that the detour path goes round"""
    touch_penalty: float = 0.0
    """penalty per step while the two agents touch (RunToGoal)"""
    upright_weight: float = 0.0
    """pay per step of this weight times the z component of the torso's up axis (1 upright)"""
    still_weight: float = 0.0
    """penalty per step of this weight times the horizontal speed (m/s) of the agent's centre of mass"""
    jump_penalty: float = 0.0
    """penalty per step while an agent's torso is above jump_z"""
    jump_z: float = 1.0
    """torso height (world z, m) above which jump_penalty applies"""
    low_penalty: float = 0.0
    """penalty per step while an agent's torso is below low_z"""
    low_z: float = 0.28
    """torso height (world z, m) below which low_penalty applies"""
    edge_penalty: float = 0.0
    """penalty per step while an agent is within edge_margin of the ring's edge (Sumo)"""
    edge_margin: float = 0.5
    """distance (m) from the ring's edge within which edge_penalty applies (Sumo)"""


OPTIONS = tuple(f.name for f in fields(GameOptions))
DEFAULTS = GameOptions()
# The options every game takes; a game lists its own besides these (`Game.own_options`).
COMMON = (
    "ctrl_weight",
    "survive_weight",
    "approach_weight",
    "progress_shaping",
    "upright_weight",
    "still_weight",
    "jump_penalty",
    "jump_z",
    "low_penalty",
    "low_z",
)


def gap(com):
    """(N, 1) horizontal distance between the two agents' centres of mass."""
    return np.hypot(com[:, 0, 0] - com[:, 1, 0], com[:, 0, 1] - com[:, 1, 1])[:, None]


def detour(com, dirs, r):
    """(N, 2) extra length of each agent's shortest path to its goal line (straight ahead along
    dirs[i]) when it must go round a disk of radius r at the other agent's centre of mass:
    tangent to the disk, along it to its side point, then straight; 0 when unobstructed."""
    p = com[:, :, :2] - com[:, ::-1, :2]  # (N, 2, 2): own xy relative to the other agent
    px, py = p[..., 0] * dirs, np.abs(p[..., 1])  # own frame: the goal line lies ahead at +x
    n = np.maximum(np.hypot(px, py), 1e-9)
    d = np.maximum(n, r)  # inside the disk: measured from its boundary
    px, py = px * d / n, py * d / n
    arc = np.arctan2(py, px) - np.arccos(r / d) - np.pi / 2  # from the tangent point to the side point
    return np.where((px < 0) & (arc > 0), np.sqrt(d * d - r * r) + r * arc + px, 0.0)


def dense_reward(
    o,
    reward,
    info,
    prev_com,
    com,
    torso_z,
    dt,
    touched=None,
    radius=None,
    dirs=None,
    touching=None,
    up=None,
    rates=None,
    facing=None,
):
    """(N, 2) dense reward of both seats under the options `o`: the game's terms re-weighted, plus the extra terms.

    reward: the step's reward (outcome + the rules' dense reward); info: its terms. Sumo: touched
    (N,), whether the agents had touched before this step (approach_until_touch); radius (N,), the
    ring's radius (edge_penalty). RunToGoal: dirs (2,), each seat's goal direction along x
    (detour_weight); touching (N,), whether the agents touch at this step (touch_penalty). up
    (N, 2): the z component of each torso's up axis (upright_weight). KickAndDefend: rates, the
    change per second of its ball terms over this step, by name (ball_progress); facing (N, 2),
    the cosine between each seat's heading and its bearing to the ball (ball_facing_weight).
    """
    # reward - sparse is the game's whole dense reward (its reward_move); reward_ctrl is the control cost, >= 0
    dense = reward - info["reward_sparse"] + (1 - o.ctrl_weight) * info["reward_ctrl"]
    dense = dense - (1 - o.survive_weight) * info["reward_survive"]
    if "reward_center" in info:
        dense = dense - (1 - o.center_weight) * info["reward_center"]
    if "reward_forward" in info:
        dense = dense - (1 - o.forward_weight) * info["reward_forward"]
    if "reward_goal_distance" in info:
        dense = dense - (1 - o.goal_distance_weight) * info["reward_goal_distance"]
    if "reward_ball_distance" in info:
        dense = dense - (1 - o.ball_distance_weight) * info["reward_ball_distance"]
    if "reward_ball_goal" in info:
        dense = dense - (1 - o.ball_goal_weight) * info["reward_ball_goal"]
    if o.ball_progress:  # a level term pays every step the ball is far; its change pays the kick (and the approach)
        for name, w in (("reward_ball_distance", o.ball_distance_weight), ("reward_ball_goal", o.ball_goal_weight)):
            dense = dense + w * (np.where(info["unstable"][:, None], 0.0, rates[name]) - info[name])
    if o.ball_dribble_weight:  # walking on through the ball toward the goal, where standing at it pays nothing
        dense = dense + o.ball_dribble_weight * np.where(info["unstable"][:, None], 0.0, rates["ball_dribble"])
    if o.ball_facing_weight:  # a steering stage: turning toward the ball pays before any step toward it does
        dense = dense + o.ball_facing_weight * facing
    if o.push_weight:  # the other agent's distance from the centre
        push = np.hypot(com[:, ::-1, 0], com[:, ::-1, 1])
        if o.progress_shaping:
            push = (push - np.hypot(prev_com[:, ::-1, 0], prev_com[:, ::-1, 1])) / dt
        dense = dense + o.push_weight * push
    if o.approach_weight:
        approach = (gap(prev_com) - gap(com)) / dt if o.progress_shaping else -gap(com)
        if o.approach_until_touch:
            approach = approach * ~touched[:, None]
        dense = dense + o.approach_weight * approach
    if o.detour_weight:
        dense = dense + o.detour_weight * (detour(prev_com, dirs, o.detour_radius) - detour(com, dirs, o.detour_radius)) / dt
    if o.touch_penalty:
        dense = dense - o.touch_penalty * touching[:, None]
    if o.upright_weight:  # a balance stage: standing straight pays, as gymnasium's HumanoidStandup pays height
        dense = dense + o.upright_weight * up
    if o.still_weight:  # ... and moving does not: a lunge forward delays a fall as well as balance does
        dense = dense - o.still_weight * np.hypot(*(com[..., :2] - prev_com[..., :2]).transpose(2, 0, 1)) / dt
    if o.jump_penalty:
        dense = dense - o.jump_penalty * (torso_z > o.jump_z)
    if o.low_penalty:
        dense = dense - o.low_penalty * (torso_z < o.low_z)
    if o.edge_penalty:
        edge = radius[:, None] + info["reward_center"]  # own distance to the edge (reward_center: -distance from the centre)
        dense = dense - o.edge_penalty * (edge < o.edge_margin)
    return dense
