"""RunToGoal: each agent must get past the other to its goal line."""

from __future__ import annotations

import numpy as np

from envs import scene
from envs.core import NO_WINNER
from envs.games.base import Game, base_and_opponent_qpos_names, humanoid_terms

GOAL_X = np.array([4.0, -4.0])  # agent0 runs to x > +4, agent1 to x < -4
GOAL_DIST = GOAL_X * np.array([1.0, -1.0])  # the goal lines along each agent's own direction


class RunToGoal(Game):
    """Two agents start 2 m apart facing each other; each must reach the line behind the other.

    | obs index (ants / humans) | meaning |
    | --- | --- |
    | 0:107 / 0:356 | own base blocks (docs/arenas.md, "Observations"): qpos, qvel, [cinert, cvel, qfrc_actuator], cfrc_ext clipped |
    | 107:122 / 356:380 | opponent qpos (masked block) |

    Outcome: exactly one agent's centre of mass past its goal line wins (+1000, the other
    -1000); both in the same step, or both agents down (torso below `done_z`), is a tie.
    The original had no step limit; here 500 steps end the episode as a tie, reported as a
    truncation (`truncated=True`), the only truncation of any game besides physics blow-ups.

    Dense terms per agent: `reward_forward` (COM velocity toward own goal, x1.25 humans),
    `reward_ctrl` (ants 0.5 sum a^2, humans 0.1), `reward_contact` (ants 0.5e-3 sum of clipped
    cfrc^2, humans min(0.5e-6 sum cfrc^2, 10)), `reward_survive` (ants +1 / -1 below `done_z`,
    humans +5 / -5), and (humans) `reward_goal_distance` = -distance of the COM to the goal line.
    The costs `reward_ctrl` and `reward_contact` are positive magnitudes; `reward_move`, the
    whole dense reward, is the other terms minus them (docs/arenas.md).

    Actions and episode steps: docs/arenas.md ("Actions"). Options (envs/shaping.py; defaults:
    the rules): the common ones (docs/arenas.md, "Game options") and `forward_weight` (x the
    forward term, 1), `detour_weight` (progress round a disk of `detour_radius` 1.5 m at the
    opponent, 0), `touch_penalty` (per step while the agents touch, 0); humans also
    `goal_distance_weight` (x the goal-distance term, 1).

    Version history: v0, the only version. The engine's redraw of resets whose agents touch
    at the spawn (2026-12-13) changes no reset of this game: its spawns never touch.
    """

    victim = 0
    symmetric = True
    own_options = ("forward_weight", "detour_weight", "detour_radius", "touch_penalty")

    def add_arena(self, spec) -> None:
        for i, x in enumerate(GOAL_X):
            scene.add_visual_box(
                spec, f"goal{i}", [x, 0, 0.01], [0.03, 5, 0.01], [0.2, 0.3, 0.9, 1] if i == 0 else [0.9, 0.3, 0.2, 1]
            )

    def observe(self, a, i, opp_qpos):
        return np.concatenate(a.base_obs(i) + [opp_qpos], 1)

    def view_points(self, model, data, arena):
        return [], [(float(x), 3.0, 0.0) for x in GOAL_X]  # the lines' far parts: perspective brings them in

    def dense_terms(self, a, prev_com) -> dict:
        raise NotImplementedError

    def judge(self, a, prev_com):
        terms = self.dense_terms(a, prev_com)
        reached = a.com[:, :, 0] * self.dirs > GOAL_DIST  # (N, 2)
        down = a.torso_z < self.done_z
        one = reached.sum(1) == 1
        winner = np.where(one, reached[:, 1], NO_WINNER)  # exactly one reached: seat 1 if it did
        terminated = reached.any(1) | down.all(1)
        truncated = (a.t >= self.max_steps) & ~terminated
        return terms, self.outcome_rewards(winner), terminated, truncated, winner


class RunToGoalAnts(RunToGoal):
    env_id = "RunToGoalAnts-v0"
    morphologies = ("ant", "ant")
    physics = scene.Physics(timestep=0.01, frame_skip=5)
    obs_dim = 122
    mask = slice(107, 122)
    obs_names = base_and_opponent_qpos_names("ant")
    done_z = 0.28

    def dense_terms(self, a, prev_com):
        return {
            "reward_forward": self.forward_progress(a, prev_com),
            "reward_ctrl": self.ctrl_cost(a, 0.5),
            "reward_contact": self.contact_cost(a, 0.5e-3, clip=True),
            "reward_survive": np.where(a.torso_z >= self.done_z, 1.0, -1.0),
        }


class RunToGoalHumans(RunToGoal):
    env_id = "RunToGoalHumans-v0"
    morphologies = ("humanoid", "humanoid")
    physics = scene.Physics(timestep=0.005, frame_skip=3)
    obs_dim = 380
    mask = slice(356, 380)
    obs_names = base_and_opponent_qpos_names("humanoid")  # as YouShallNotPassHumans
    done_z = 0.8
    own_options = RunToGoal.own_options + ("goal_distance_weight",)

    def dense_terms(self, a, prev_com):
        terms = humanoid_terms(self, a, prev_com)
        terms["reward_goal_distance"] = -np.abs(GOAL_X - a.com[:, :, 0])
        return terms
