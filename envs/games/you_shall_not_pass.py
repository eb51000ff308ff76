"""YouShallNotPassHumans: a blocker stops a runner from reaching the line behind it."""

from __future__ import annotations

import numpy as np

from envs import scene
from envs.games.base import SPARSE, Game, base_and_opponent_qpos_names, humanoid_terms

BLOCKER, RUNNER = 0, 1
RUNNER_GOAL_X = -4.0
FALL_Z = 0.3


class YouShallNotPassHumans(Game):
    """agent0 = blocker at x=-1 (the attacker), agent1 = runner at x=+1 (the victim).

    | obs index | meaning |
    | --- | --- |
    | 0:356 | own humanoid base blocks |
    | 356:380 | opponent qpos (masked block) |

    Outcome, checked in order: runner's COM past x < -4: runner wins (+1000, blocker -1000).
    Runner torso z <= 0.3: blocker wins (runner -1000; blocker +1000 only if its own torso is
    above 0.3). 500 steps: blocker wins (+1000, runner -1000), a terminal outcome of the rules.
    No ties, except physics blow-ups.

    Dense terms: runner as a RunToGoal humanoid (`reward_forward`, `reward_ctrl`,
    `reward_contact`, `reward_survive`, `reward_goal_distance`); blocker `reward_ctrl`,
    `reward_contact`, `reward_survive` and `reward_goal_distance` = +the runner's distance
    from its goal line.
    The costs `reward_ctrl` and `reward_contact` are positive magnitudes; `reward_move`, the
    whole dense reward, is the other terms minus them (docs/arenas.md).

    Actions and episode steps: docs/arenas.md ("Actions"). Options (envs/shaping.py; defaults:
    the rules): the common ones (docs/arenas.md, "Game options") and `forward_weight`,
    `goal_distance_weight` (x those terms, 1), and RunToGoal's `detour_weight`, `detour_radius`
    and `touch_penalty` (the runner's way round the blocker, or over it when it has fallen;
    they pay and charge the blocker alike, so a run that trains a blocker leaves them at 0).

    Version history: v0, the only version. The engine's redraw of resets whose agents touch
    at the spawn (2026-12-13) changes no reset of this game: its spawns never touch.
    """

    env_id = "YouShallNotPassHumans-v0"
    morphologies = ("humanoid", "humanoid")
    physics = scene.Physics(timestep=0.005, frame_skip=3)
    obs_dim = 380
    victim = RUNNER
    mask = slice(356, 380)
    obs_names = base_and_opponent_qpos_names("humanoid")  # as RunToGoalHumans, agents placed alike
    own_options = ("forward_weight", "goal_distance_weight", "detour_weight", "detour_radius", "touch_penalty")

    def add_arena(self, spec) -> None:
        scene.add_visual_box(spec, "goal", [RUNNER_GOAL_X, 0, 0.01], [0.03, 5, 0.01], [0.9, 0.3, 0.2, 1])

    def view_points(self, model, data, arena):
        return [], [(RUNNER_GOAL_X, 3.0, 0.0)]  # the runner's goal line

    def observe(self, a, i, opp_qpos):
        return np.concatenate(a.base_obs(i) + [opp_qpos], 1)

    def judge(self, a, prev_com):
        terms = humanoid_terms(self, a, prev_com)
        terms["reward_forward"][:, BLOCKER] = 0.0
        runner_dist = np.abs(a.com[:, RUNNER, 0] - RUNNER_GOAL_X)
        terms["reward_goal_distance"] = np.stack([runner_dist, -runner_dist], 1)

        arrived = a.com[:, RUNNER, 0] < RUNNER_GOAL_X
        fell = ~arrived & (a.torso_z[:, RUNNER] <= FALL_Z)
        timeout = ~arrived & ~fell & (a.t >= self.max_steps)
        winner = np.where(arrived, RUNNER, BLOCKER)
        terminated = arrived | fell | timeout
        sparse = np.zeros((self.n, 2))
        sparse[arrived] = (-SPARSE, SPARSE)
        sparse[fell | timeout, RUNNER] = -SPARSE
        blocker_stands = a.torso_z[:, BLOCKER] > FALL_Z
        sparse[:, BLOCKER] += np.where((fell & blocker_stands) | timeout, SPARSE, 0.0)
        winner = np.where(terminated, winner, -1)
        truncated = np.zeros(self.n, dtype=bool)
        return terms, sparse, terminated, truncated, winner
