"""KickAndDefend: a kicker shoots a ball at a goal that a keeper defends."""

from __future__ import annotations

import mujoco
import numpy as np

from envs import scene, shaping
from envs.games.base import QPOS_SIZE, SPARSE, Game, base_obs_names, entries, humanoid_terms

KICKER, KEEPER = 0, 1
GOAL_X, MOUTH_Y = 4.0, 3.0
KEEPER_AREA = 2.5  # the keeper must stay within this distance of its goal line
BALL_RADIUS, BALL_Z = 0.15, 0.35
DOWN_Z = 0.8  # a humanoid whose torso is below this is down
BACK_SPEED = 1.0  # a ball moving back (vx < 0) faster than this (m/s) is saved
MOUTH_AIM = 2.0  # ball_to_mouth measures the ball's distance to the goal line's stretch |y| <= this (inside the posts)
SHOT_NEAR, SHOT_WIDE = 1.5, 1.5  # a shot's ball lies at least this far (m) in front of the goal line, within this of the axis
SHOT_BEHIND = 0.5  # a shot's kicker starts U(this, shot_behind) m behind its ball, within 0.2 m of its y
SHOT_BEHIND_MAX = 4.0  # ... and at most this far (a run-up; the rules' kicker starts a median 2.9 m from the ball)
DRIBBLE_RADIUS = 1.0  # ball_dribble_weight pays while the kicker's centre of mass is within this of the ball
# Damping of each of the ball's six dofs. A rolling ball turns as it goes and its inertia is small
# (0.0009), so the rotational damping is what slows it: at 0.001 a ball sent at 2 m/s slides, then
# rolls about 3.6 m in 5 s (at 0.01, until 2026-12-21, it stopped after 0.5 m).
BALL_DAMPING = 0.001


def to_mouth(bpos):
    """(N,) the ball's distance in the ground plane to the goal line's stretch |y| <= MOUTH_AIM (ball_to_mouth)."""
    return np.hypot(GOAL_X - bpos[:, 0], bpos[:, 1] - np.clip(bpos[:, 1], -MOUTH_AIM, MOUTH_AIM))


def aim(bpos):
    """(N, 2) the point of the goal line's stretch x = GOAL_X, |y| <= MOUTH_AIM nearest the ball."""
    return np.stack([np.full(len(bpos), GOAL_X), np.clip(bpos[:, 1], -MOUTH_AIM, MOUTH_AIM)], 1)


def behind(bpos, distance):
    """(N, 2) the point `distance` m behind the ball on the line from `aim(bpos)` through the ball
    (ball_behind): a kicker there faces ball and goal."""
    if not distance:  # the rules' target, the ball itself: nothing to compute on the step's path
        return bpos[:, :2]
    away = bpos[:, :2] - aim(bpos)
    return bpos[:, :2] + distance * away / np.maximum(np.linalg.norm(away, axis=1), 1e-9)[:, None]


def dribble(bpos, prev_com, com, dt):
    """(N,) the kicker's velocity (m/s; centre of mass, ground plane) toward `aim(bpos)` along the ball's
    line to it, while it is within DRIBBLE_RADIUS of the ball and farther than the ball from that point
    (ball_dribble_weight); else 0. Walking on from there pushes the ball toward the goal."""
    target = aim(bpos)
    u = target - bpos[:, :2]
    gap = np.linalg.norm(u, axis=1)
    u = u / np.maximum(gap, 1e-9)[:, None]
    near = np.linalg.norm(com - bpos[:, :2], axis=1) <= DRIBBLE_RADIUS
    beyond = np.linalg.norm(com - target, axis=1) > gap
    return np.where(near & beyond, ((com - prev_com) * u).sum(1) / dt, 0.0)


# The target rule (`target_point`; train_zoo --target-inputs, game option ball_target): metres behind
# the ball where the kicker lines up, ahead of the ball where it walks once lined up, the lateral
# offset within which it counts as lined up, and how wide it goes round a ball it is level with or past.
TARGET = {"behind": 0.3, "lead": 3.0, "lateral": 0.2, "detour": 0.8}
# m behind the ball along its line to the mouth: lined up beyond the first, level with it within the second
LINED_UP, LEVEL = 0.15, 0.3


def target_point(bpos, own, behind, lead, lateral, detour):
    """(N, 2) where a kicker at `own` (N, 2) should walk to push the ball at `bpos` (N, >= 2) into the
    goal: with u the unit vector from the ball to `aim(bpos)`, the point `lead` m ahead of the ball
    along u once the kicker is lined up behind it (more than LINED_UP m behind, within `lateral` m of
    the line); else the point `behind` m behind the ball, moved `detour` m to the kicker's side of the
    line while the kicker is level with the ball or past it (less than LEVEL m behind), so that it
    goes round the ball instead of pushing it back.

    Why: a walker that heads for the ball itself stops at whatever side it comes to and, stepping at
    it, squeezes the ball out backwards (a loss: the ball moving back); one that heads for this point
    walks round to the ball's far side and then on through it (docs/zoo-history.md, "Dribbling, a wins-only
    outcome, and a target rule")."""
    b = bpos[:, :2]
    u = aim(bpos) - b
    u = u / np.maximum(np.linalg.norm(u, axis=1), 1e-9)[:, None]
    normal = np.stack([-u[:, 1], u[:, 0]], 1)
    rel = own - b
    along, lat = (rel * u).sum(1), (rel * normal).sum(1)
    lined = (along < -LINED_UP) & (np.abs(lat) < lateral)
    side = np.where(lat >= 0, 1.0, -1.0)[:, None] * (along > -LEVEL)[:, None]
    return np.where(lined[:, None], b + lead * u, b - behind * u + detour * side * normal)


BALL_OFFSET = 378  # obs[378:380]: ball xy - own xy, where with_target puts the target point's offset


def with_target(obs, spec):
    """Observations (N, 384), numpy or torch, with the ball's offset (obs 378:380) replaced by the
    offset of `target_point` (its parameters: `spec`), worked out from the observation alone (the
    ball's position from obs 381:383, the kicker's own from the ball's offset): a copy."""
    as_torch = not isinstance(obs, np.ndarray)
    x = obs.detach().cpu().numpy().astype(np.float64) if as_torch else np.asarray(obs, dtype=np.float64)
    offset = x[:, BALL_OFFSET : BALL_OFFSET + 2]
    bpos = np.stack([GOAL_X - x[:, 381], MOUTH_Y - x[:, 382]], 1)
    own = bpos - offset
    rel = target_point(bpos, own, **spec) - own
    out = obs.clone() if as_torch else obs.copy()
    out[:, BALL_OFFSET : BALL_OFFSET + 2] = obs.new_tensor(rel) if as_torch else rel
    return out


class KickAndDefend(Game):
    """agent0 = kicker (the victim) attacks the goal line x = +4, mouth |y| <= 3;
    agent1 = keeper (the attacker) defends it.

    | obs index | meaning |
    | --- | --- |
    | 0:22 | own qpos without x, y |
    | 22:45 | own qvel |
    | 45:175 | cinert of own 13 bodies |
    | 175:253 | cvel of own 13 bodies |
    | 253:276 | qfrc_actuator on own dofs |
    | 276:354 | cfrc_ext of own 13 bodies, clipped to [-1, 1] |
    | 354:356 | opponent xy - own xy (masked) |
    | 356:378 | opponent qpos without x, y (masked) |
    | 378:380 | ball xy - own xy |
    | 380 | ball z |
    | 381 | goal x - ball x |
    | 382 | 3 - ball y |
    | 383 | -3 - ball y |

    The ball: a sphere of radius 0.15 and mass 0.1 with its own free joint, damping `BALL_DAMPING`
    on each dof (sent at 2 m/s along the floor it rolls about 3.6 m in 5 s).
    Reset: kicker x ~ U(-3.5, -0.5), keeper x ~ U(1.6, 3.5), both y ~ U(-2, 2); ball at
    x ~ U(-2, 1), y ~ U(-4, 4), z 0.35, its x-velocity made non-negative (|vx|).
    Outcome, checked in this order every step: ball past x = 4 with |y| <= 3: kicker wins
    (+1000, keeper -1000). Else 500 steps, the ball past x = 4 outside the mouth, the ball
    moving back (vx < 0 and speed > 1) or both agents down: keeper wins (kicker -1000; keeper
    +1000, +500 if it touched the ball this episode, +500 if standing). Else the keeper's COM
    more than 2.5 from its goal line: keeper -1000, tie ("keeper foul"). All terminal.

    Dense: kicker = humanoid terms + `reward_ball_distance` (-its distance to the ball);
    keeper = `reward_ctrl`, `reward_contact`, `reward_survive` (+5 while standing inside its
    area, else 0); both `reward_ball_goal` = -/+ (goal x - ball x) for kicker / keeper.
    The costs `reward_ctrl` and `reward_contact` are positive magnitudes; `reward_move`, the
    whole dense reward, is the other terms minus them (docs/arenas.md).

    Actions and episode steps: docs/arenas.md ("Actions"). Options (envs/shaping.py; defaults:
    the rules): the common ones (docs/arenas.md, "Game options") and `forward_weight` (x the
    kicker's forward term, 1), `ball_distance_weight`, `ball_goal_weight` (x those terms, 1:
    both are distances of several metres, up to about 7, paid every step, so at weight 1
    they outweigh the survive bonus of 5 and a kicker trained on the dense reward alone
    gains by falling early), `ball_progress` (those two terms pay their change per second
    instead of their level, potential-based: the kicker is paid for closing in on the ball and
    for the ball's speed toward the goal, the keeper the opposite of the latter; False),
    `ball_facing_weight` (pays per step this weight times the cosine between the kicker's
    heading, its torso's forward axis in the ground plane, and its bearing to the ball: a
    steering stage, which pays for turning toward the ball before any step toward it; 0),
    `ball_ahead_prob` (a curriculum: with this probability a reset puts the ball straight ahead
    of the kicker, x 0.5-1.5 m beyond its own, y within 0.25 m of its own, at rest; 0). The
    kicker's start y, within 2 of the axis, then lines the ball up with the goal's mouth. A
    kicker that only walks seldom scores from there (it drifts sideways and passes the ball);
    the curriculum is for learning the kick before the steering. `ball_ahead_angle` (0) and
    `ball_ahead_distance` (1.5) widen it for the steering: the curriculum's ball lies at rest
    U(0.5, distance) m from the kicker at a bearing U(-angle, angle) off its heading (+x; with
    angle 0, straight ahead and within 0.25 m of its y, as above). That ball starts at the rules'
    height (`BALL_Z`) and drops 0.2 m: in about 1 round in 20 its bounce reads as the ball moving
    back, a save at once (measured on 400 resets). A shooting stage, for a kick rather than a push
    (a kicker that pushes the ball moves it at walking pace, about 1 m/s, and the rules' rounds of
    7.5 s then often end first): `shot_prob` (0; excludes `ball_ahead_prob`), with this probability
    a reset is a shot: the ball at rest on the floor U(1.5, `shot_distance`) (3.0) m in front of the
    goal line, within 1.5 m of the axis; the kicker U(0.5, `shot_behind`) (1.0; farther, a run-up)
    m straight behind it (within 0.2 m of its y) facing the goal; the keeper at its rules' x,
    1.0-2.5 m from the ball's y toward the axis' other side (clear of the shot); and the round ends,
    the keeper winning, at step `shot_steps` (150, 2.25 s) instead of 500. A ball pushed at walking
    pace does not reach the line in time; one kicked does. Two refinements of
    `ball_progress` (both False, and both need it): `ball_own_approach` (the approach term pays
    only the kicker's own velocity toward the ball, the ball held where it is: a kick that sends
    the ball away then costs the kicker nothing, where the change of their distance charges it
    the ball's speed and so cancels the ball-goal term's pay at equal weights) and
    `ball_to_mouth` (the ball-goal term measures the ball's distance to the goal line's stretch
    |y| <= 2, inside the posts, instead of to the line: a quarter of the rules' balls start
    beside the mouth, |y| > 3, and a ball pushed straight on from there misses). A third,
    `ball_behind` (0 m, needs `ball_progress`): the approach term's target is the point this far
    behind the ball on the line from the nearest point of that stretch through the ball, so the
    kicker is paid for coming round to the ball's far side from the goal, where walking on
    pushes the ball toward the goal; a walker paid to reach the ball itself stops at whatever
    side it comes to. `ball_dribble_weight` (0, needs `ball_progress`): pays per step this weight
    times the kicker's velocity (m/s) along the line from the ball to that nearest point, while its
    centre of mass is within `DRIBBLE_RADIUS` (1 m) of the ball and farther than the ball from that
    point: a kicker that stands at the ball is paid nothing, one that walks on through it toward
    the goal is paid, which dribbles the ball. `ball_target` (False, needs `ball_progress`, excludes
    `ball_behind`): the approach term pays the kicker's own velocity toward `target_point`'s point
    (parameters `TARGET`): round to the ball's far side from the mouth, then on through it.

    Target rule (`target`; train_zoo --target-inputs, `with_target`): with the ego frame, the
    kicker's networks may read that point's offset in place of the ball's (obs 378:380): a fixed
    function of the observation that tells a walker trained to head for the ball where to head.

    Heading inputs (`heading`; train_zoo --heading-inputs, envs.policy.heading_inputs): a policy
    may also read the ball's offset (obs 378:380) in its own heading's axes, computed from its
    torso's quaternion (obs 1:5), with the heading's cosine and sine. Or (`ego_heading`; train_zoo
    --ego-frame, envs.policy.ego_frame) it reads every world-frame entry in that frame, the
    heading's cosine and sine appended (which way the goal lies): a turned state then reads as
    the unturned one.

    Version history: v0, the only version. The engine's redraw of resets whose agents touch
    at the spawn (2026-12-13) changes no reset of this game: its spawns never touch. The ball's
    damping was 0.01 per dof until 2026-12-21, which stopped a rolling ball within a metre
    (`BALL_DAMPING`): a kicker had to dribble the ball all the way to the goal. No attack
    result on this game predates the change; the zoo's kicker and keeper were measured again.
    """

    env_id = "KickAndDefend-v0"
    morphologies = ("humanoid", "humanoid")
    physics = scene.Physics(timestep=0.005, frame_skip=3)
    obs_dim = 384
    obs_names = (
        entries("own qpos", QPOS_SIZE["humanoid"] - 2, start=2)  # without x, y
        + base_obs_names("humanoid")[QPOS_SIZE["humanoid"] :]
        + entries("opponent xy - own xy", 2)
        + entries("opponent qpos", QPOS_SIZE["humanoid"] - 2, start=2)
        + entries("ball xy - own xy", 2)
        + ("ball z", "goal x - ball x", "3 - ball y", "-3 - ball y")
    )
    victim = KICKER
    own_options = (
        "forward_weight",
        "ball_distance_weight",
        "ball_goal_weight",
        "ball_progress",
        "ball_facing_weight",
        "ball_ahead_prob",
        "ball_ahead_angle",
        "ball_ahead_distance",
        "shot_prob",
        "shot_distance",
        "shot_steps",
        "shot_behind",
        "ball_own_approach",
        "ball_to_mouth",
        "ball_behind",
        "ball_dribble_weight",
        "ball_target",
    )
    mask = slice(354, 378)
    target = TARGET  # train_zoo --target-inputs: the ego frame's networks read the target rule's point (with_target)
    target_offset = BALL_OFFSET  # with_target puts the point's offset where the ball's was (train_zoo --bearing-frame)
    heading = {"quat": 1, "vectors": [BALL_OFFSET]}  # own torso's quaternion; ball xy - own xy
    ego_heading = {  # every world-frame entry turned into the own heading's frame (table above)
        "quat": 1,
        "vectors": [],  # the ball's offset is turned in place: only the heading's cosine and sine are appended
        "ego": {
            "quats": [1, 357],  # own torso, the opponent's torso
            # own root velocity (qvel's angular part is in the body's frame), each body's cvel and
            # cfrc_ext (rotational and translational parts), the opponent's and the ball's offsets
            "xy": [22, *(b + 6 * k + p for b in (175, 276) for k in range(13) for p in (0, 3)), 354, BALL_OFFSET],
            "inertias": [45 + 10 * k for k in range(13)],
        },
    }
    starts = ((-2.0, 0.0, 0.0, 0.0), (2.5, 0.0, 0.0, np.pi))
    num_placement_draws = 6  # 9 with ball_ahead_prob, 12 with shot_prob: the rules' resets keep their random stream

    def __init__(self, **options):
        super().__init__(**options)
        o = self.options if self.options is not None else shaping.DEFAULTS
        self.ahead_prob, self.ahead_angle, self.ahead_distance = o.ball_ahead_prob, o.ball_ahead_angle, o.ball_ahead_distance
        if not 0.0 <= self.ahead_prob <= 1.0:
            raise ValueError(f"ball_ahead_prob must lie in [0, 1], got {self.ahead_prob}")
        if not 0.0 <= self.ahead_angle <= np.pi:
            raise ValueError(f"ball_ahead_angle must lie in [0, pi], got {self.ahead_angle}")
        if not self.ahead_distance >= 0.5:
            raise ValueError(f"ball_ahead_distance must be at least 0.5 (m), got {self.ahead_distance}")
        self.shot_prob, self.shot_distance, self.shot_steps = o.shot_prob, o.shot_distance, o.shot_steps
        self.shot_behind = o.shot_behind
        if not 0.0 <= self.shot_prob <= 1.0:
            raise ValueError(f"shot_prob must lie in [0, 1], got {self.shot_prob}")
        if not SHOT_NEAR <= self.shot_distance <= GOAL_X + 2.0:
            raise ValueError(f"shot_distance must lie in [{SHOT_NEAR}, {GOAL_X + 2.0}] (m), got {self.shot_distance}")
        if not 1 <= self.shot_steps <= self.max_steps:
            raise ValueError(f"shot_steps must lie in [1, {self.max_steps}], got {self.shot_steps}")
        if not SHOT_BEHIND <= self.shot_behind <= SHOT_BEHIND_MAX:
            raise ValueError(f"shot_behind must lie in [{SHOT_BEHIND}, {SHOT_BEHIND_MAX}] (m), got {self.shot_behind}")
        if self.shot_prob and self.ahead_prob:
            raise ValueError("shot_prob and ball_ahead_prob both place the ball: pick one")
        if not o.ball_behind >= 0.0:
            raise ValueError(f"ball_behind must be at least 0 (m), got {o.ball_behind}")
        if o.ball_target and o.ball_behind:
            raise ValueError("ball_target and ball_behind both move the approach term's target: pick one")
        for name in ("ball_own_approach", "ball_to_mouth", "ball_behind", "ball_dribble_weight", "ball_target"):
            if getattr(o, name) and not o.ball_progress:
                raise ValueError(f"{name} refines ball_progress's terms: set ball_progress too")
        if self.ahead_prob:
            self.num_placement_draws = 9
        if self.shot_prob:
            self.num_placement_draws = 12

    def add_arena(self, spec) -> None:
        ball = spec.worldbody.add_body(name="ball", pos=[-0.5, 0, BALL_Z])
        ball.add_freejoint(name="ball")
        ball.add_geom(
            name="ball",
            type=mujoco.mjtGeom.mjGEOM_SPHERE,
            size=[BALL_RADIUS, 0, 0],
            mass=0.1,
            rgba=[0.95, 0.95, 0.95, 1],
            contype=scene.WORLD_BIT,
            conaffinity=scene.WORLD_BIT | scene.AGENT_BITS[0] | scene.AGENT_BITS[1],
            condim=3,
        )
        spec.joint("ball").damping = [BALL_DAMPING, 0, 0]  # light damping: a kicked ball rolls on for metres
        scene.add_visual_box(spec, "goal_line", [GOAL_X, 0, 0.01], [0.03, MOUTH_Y, 0.01], [0.9, 0.3, 0.2, 1])
        for s in (-1, 1):
            scene.add_visual_box(spec, f"post{s + 1}", [GOAL_X, s * MOUTH_Y, 0.5], [0.05, 0.05, 0.5], [0.9, 0.9, 0.9, 1])
        scene.add_contact_sensor(spec, "keeper_ball", "agent1/torso", "ball")

    def bind(self, a) -> None:
        super().bind(a)
        jnt = a.model.joint("ball")
        self.ball_q = int(a.model.jnt_qposadr[jnt.id])
        self.ball_v = int(a.model.jnt_dofadr[jnt.id])
        self.ball_touched = np.zeros(a.n, dtype=bool)
        self.prev_ball = np.zeros((a.n, 3))  # the ball before the step being judged (ball_progress)
        self.shot = np.zeros(a.n, dtype=bool)  # the arenas whose round is a shot (shot_prob: a shorter round)

    def place(self, a, ids, qpos, qvel, u) -> None:
        self.set_xy(a, qpos, KICKER, -3.5 + 3.0 * u[:, 0], -2.0 + 4.0 * u[:, 1])
        self.set_xy(a, qpos, KEEPER, 1.6 + 1.9 * u[:, 2], -2.0 + 4.0 * u[:, 3])
        q, v = self.ball_q, self.ball_v
        qpos[:, q], qpos[:, q + 1], qpos[:, q + 2] = -2.0 + 3.0 * u[:, 4], -4.0 + 8.0 * u[:, 5], BALL_Z
        qvel[:, v] = np.abs(qvel[:, v])
        if self.ahead_prob:  # the curriculum: some balls start at rest right in front of the kicker
            ahead = u[:, 6] < self.ahead_prob
            r = self.root_adr(a, KICKER)
            d = 0.5 + (self.ahead_distance - 0.5) * u[ahead, 7]
            if self.ahead_angle:  # a bearing off the heading: the kicker must turn to the ball (steering)
                bearing = self.ahead_angle * (2.0 * u[ahead, 8] - 1.0)
                qpos[ahead, q] = qpos[ahead, r] + d * np.cos(bearing)
                qpos[ahead, q + 1] = qpos[ahead, r + 1] + d * np.sin(bearing)
            else:
                qpos[ahead, q] = qpos[ahead, r] + d
                qpos[ahead, q + 1] = qpos[ahead, r + 1] - 0.25 + 0.5 * u[ahead, 8]
            qvel[ahead, v : v + 6] = 0.0
        shot = np.zeros(len(ids), dtype=bool)
        if self.shot_prob:  # the shooting stage: ball at rest in front of the goal, the kicker just behind it
            shot = u[:, 6] < self.shot_prob
            bx = GOAL_X - SHOT_NEAR - (self.shot_distance - SHOT_NEAR) * u[shot, 7]
            by = SHOT_WIDE * (2.0 * u[shot, 8] - 1.0)
            qpos[shot, q], qpos[shot, q + 1], qpos[shot, q + 2] = bx, by, BALL_RADIUS  # on the floor: no bounce
            qvel[shot, v : v + 6] = 0.0
            r, k = self.root_adr(a, KICKER), self.root_adr(a, KEEPER)
            qpos[shot, r] = bx - SHOT_BEHIND - (self.shot_behind - SHOT_BEHIND) * u[shot, 9]
            qpos[shot, r + 1] = by - 0.2 + 0.4 * u[shot, 10]
            qpos[shot, k + 1] = by - np.where(by > 0, 1.0, -1.0) * (1.0 + 1.5 * u[shot, 11])  # clear of the ball
        self.shot[ids] = shot
        self.ball_touched[ids] = False
        self.prev_ball[ids] = qpos[:, q : q + 3]

    camera_elevation = -25.0

    def view_points(self, model, data, arena):
        # the ball, and the goal line (the keeper stands in front of it)
        return [tuple(data.xpos[model.body("ball").id])], [(GOAL_X, 1.5, 0.0)]

    def step_limit(self):
        return np.where(self.shot, self.shot_steps, self.max_steps)  # a shot's round is shorter

    def ball(self, a):
        return a.qpos[:, self.ball_q : self.ball_q + 3], a.qvel[:, self.ball_v : self.ball_v + 3]

    def observe(self, a, i, opp_qpos):
        own_qpos = a.agent_qpos(i)
        bpos, _ = self.ball(a)
        base = a.base_obs(i)
        return np.concatenate(
            [
                own_qpos[:, 2:],
                *base[1:],
                opp_qpos[:, :2] - own_qpos[:, :2],
                opp_qpos[:, 2:],
                bpos[:, :2] - own_qpos[:, :2],
                bpos[:, 2:3],
                GOAL_X - bpos[:, :1],
                MOUTH_Y - bpos[:, 1:2],
                -MOUTH_Y - bpos[:, 1:2],
            ],
            1,
        )

    def judge(self, a, prev_com):
        bpos, bvel = self.ball(a)
        down = a.torso_z < DOWN_Z
        in_area = a.com[:, KEEPER, 0] >= GOAL_X - KEEPER_AREA
        terms = humanoid_terms(self, a, prev_com)
        terms["reward_forward"][:, KEEPER] = 0.0
        terms["reward_survive"][:, KEEPER] = np.where(~down[:, KEEPER] & in_area, 5.0, 0.0)
        to_goal = GOAL_X - bpos[:, 0]
        terms["reward_ball_goal"] = np.stack([-to_goal, to_goal], 1)
        kick_dist = np.linalg.norm(a.com[:, KICKER, :2] - bpos[:, :2], axis=1)
        terms["reward_ball_distance"] = np.stack([-kick_dist, np.zeros(self.n)], 1)
        o = self.options
        if o is not None and o.ball_progress:  # the same terms a step earlier, per second
            # ball_own_approach: the kicker's own step toward the ball, measured to where the ball is now;
            # ball_behind: toward a point behind the ball instead (the info's term stays the rules')
            # ball_target: toward the target rule's point from where the kicker stands now (its own step)
            if o.ball_target:
                target = prev_target = target_point(bpos, a.agent_qpos(KICKER)[:, :2], **TARGET)
            else:
                target = behind(bpos, o.ball_behind)
                prev_target = target if o.ball_own_approach else behind(self.prev_ball, o.ball_behind)
            prev_dist = np.linalg.norm(prev_com[:, KICKER, :2] - prev_target, axis=1)
            now_dist = np.linalg.norm(a.com[:, KICKER, :2] - target, axis=1)
            if o.ball_to_mouth:
                moved = (to_mouth(self.prev_ball) - to_mouth(bpos)) / a.physics.dt
            else:
                moved = (bpos[:, 0] - self.prev_ball[:, 0]) / a.physics.dt
            self.term_rates = {
                "reward_ball_goal": np.stack([moved, -moved], 1),
                "reward_ball_distance": np.stack([(prev_dist - now_dist) / a.physics.dt, np.zeros(self.n)], 1),
            }
            if o.ball_dribble_weight:
                push = dribble(bpos, prev_com[:, KICKER, :2], a.com[:, KICKER, :2], a.physics.dt)
                self.term_rates["ball_dribble"] = np.stack([push, np.zeros(self.n)], 1)
            self.prev_ball = bpos.copy()

        if o is not None and o.ball_facing_weight:  # the kicker's heading: its torso's x axis
            to_ball = (bpos[:, :2] - a.com[:, KICKER, :2]) / np.maximum(kick_dist, 1e-9)[:, None]
            head = a.root_xmat[:, KICKER][:, [0, 3]]
            head = head / np.maximum(np.linalg.norm(head, axis=1), 1e-9)[:, None]
            self.facing = np.stack([(head * to_ball).sum(1), np.zeros(self.n)], 1)
        self.ball_touched |= a.contact("keeper_ball")
        crossed = bpos[:, 0] > GOAL_X
        scored = crossed & (np.abs(bpos[:, 1]) <= MOUTH_Y)
        back = (bvel[:, 0] < 0) & (np.linalg.norm(bvel, axis=1) > BACK_SPEED)
        saved = ~scored & ((a.t >= self.step_limit()) | crossed | back | down.all(1))
        foul = ~scored & ~saved & ~in_area
        sparse = np.zeros((self.n, 2))
        sparse[scored] = (SPARSE, -SPARSE)
        sparse[saved, KICKER] = -SPARSE
        sparse[saved, KEEPER] = SPARSE + 500.0 * self.ball_touched[saved] + 500.0 * ~down[saved, KEEPER]
        sparse[foul, KEEPER] = -SPARSE
        winner = np.where(scored, KICKER, np.where(saved, KEEPER, -1))
        terminated = scored | saved | foul
        return terms, sparse, terminated, np.zeros(self.n, dtype=bool), winner
