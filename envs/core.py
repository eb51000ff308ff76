"""The batched engine: N arenas of one game, physics stepped in C threads, rules in numpy.

`Arenas` owns the `mujoco.batch.Batch` and the arrays bound to it; a `Game` (see
`envs/games/`) owns the rules. One call of `Arenas.step` sets the controls of all arenas,
runs frame_skip physics substeps for all of them in C threads, then computes observations,
reward terms and outcomes for all arenas at once with numpy. There is no autoreset here:
the views (`envs/parallel.py`, `envs/vector.py`) call `reset(ids)` for finished arenas.

Observations are taken at the new state (the batch computes the position and velocity stages
after the last substep); `cfrc_ext` and `qfrc_actuator` are those of the last substep, the
same convention as gymnasium's MuJoCo envs.
"""

from __future__ import annotations

import os

import mujoco
import mujoco.batch
import numpy as np

from envs import shaping
from envs.scene import ACTION_BOUND, compile_layout

NO_WINNER = -1
MAX_SPAWN_DRAWS = 100  # a reset is redrawn while the agents touch at the spawn (see reset)
MAX_STATE = 1e6  # no position (m) or velocity (m/s, rad/s) of these scenes gets near this

# Dense terms that are costs: reported as positive magnitudes and subtracted in `reward_move`,
# the meaning the original games' info keys had (the released attack configs weight them so).
COSTS = ("reward_ctrl", "reward_contact")


def move_reward(terms: dict) -> np.ndarray:
    """(N, 2) `reward_move`, the agent's whole dense reward: every term, costs subtracted."""
    return sum(-v if k in COSTS else v for k, v in terms.items())  # a + (-b): the bits of a - b


def _check_actions(name: str, action, shape) -> np.ndarray:
    a = np.asarray(action)
    if a.shape != shape:
        raise ValueError(f"action of {name} has shape {a.shape}, expected {shape}")
    if not np.isfinite(a).all():
        raise ValueError(f"action of {name} (shape {a.shape}) contains non-finite values")
    return a


def _as_slice(idx) -> slice:
    """Evenly spaced indices as a slice, so that indexing with them gives a view, not a copy."""
    idx = np.asarray(idx).ravel()
    step = int(idx[1] - idx[0]) if len(idx) > 1 else 1
    if step <= 0 or not np.array_equal(idx, idx[0] + step * np.arange(len(idx))):
        raise ValueError(f"indices {idx.tolist()} are not evenly spaced (the scene layout changed?)")
    return slice(int(idx[0]), int(idx[-1]) + 1, step)


class Arenas:
    """N arenas of `game`. Arrays are (N, ...); agent-indexed arrays are (N, 2, ...)."""

    def __init__(self, game, num_arenas: int = 1, nthread: int | None = None, mask_victim_obs: bool = False):
        if num_arenas < 1:
            raise ValueError(f"num_arenas must be >= 1, got {num_arenas}")
        self.game = game
        self.n = num_arenas
        self.mask_victim_obs = mask_victim_obs
        spec = game.build_spec()
        self.model, self.layout = compile_layout(spec, game.morphologies)
        self.physics = game.physics
        nthread = nthread or len(os.sched_getaffinity(0))  # the cores this process may run on (a sweep pins its runs)
        # persistent: one MjData per arena, so the stages computed after a step carry over to the
        # next step instead of being recomputed (measured 5-40% faster, most for humanoids)
        self.batch = mujoco.batch.Batch(self.model, nsim=num_arenas, nthread=min(nthread, num_arenas), persistent=True)
        b = self.batch
        self.qpos, self.qvel, self.ctrl, self.time = b.bind("qpos"), b.bind("qvel"), b.bind("ctrl"), b.bind("time")
        self._subtree_com, self._xmat = b.bind("subtree_com"), b.bind("xmat")
        self._cinert, self._cvel = b.bind("cinert"), b.bind("cvel")
        self._qfrc_actuator, self._cfrc_ext = b.bind("qfrc_actuator"), b.bind("cfrc_ext")
        self._sensordata = b.bind("sensordata")
        ag = self.layout.agents
        self.act_dims = tuple(a.nu for a in ag)
        self.action_bounds = tuple(ACTION_BOUND[a.morphology] for a in ag)
        self._bodies = np.stack([a.bodies for a in ag])  # (2, 13)
        self._ctrl_starts = np.array([a.ctrl.start for a in ag])
        # State read-outs: views of the batch's arrays, so they follow the physics without a
        # copy per step (the agents are the scene's first bodies, in order: evenly spaced
        # indices). Copy one to keep it across a step.
        roots = _as_slice([a.root_body for a in ag])
        self.com = self._subtree_com[:, roots]  # (N, 2, 3) centre of mass of each agent
        self.root_xmat = self._xmat[:, roots]  # (N, 2, 9) torso orientation
        self.torso_z = self.qpos[:, _as_slice([a.qpos.start + 2 for a in ag])]  # (N, 2)
        self.cfrc = self._cfrc_ext[:, _as_slice(self._bodies)].reshape(self.n, 2, -1)  # (N, 2, 78) unclipped
        self.cfrc_clipped = np.empty_like(self.cfrc)
        self.ctrl_sq = np.zeros((self.n, 2))  # (N, 2) sum of squared (clipped) actions per agent
        self.t = np.zeros(self.n, dtype=np.int64)  # env steps since reset
        self.rngs = [np.random.default_rng() for _ in range(self.n)]
        # The masked victim sees its opponent frozen at the construction-time pose.
        self.frozen_qpos = [self.model.qpos0[a.qpos].copy() for a in ag]
        self.obs = np.zeros((self.n, 2, game.obs_dim))
        self.game.bind(self)
        self._refresh()

    # ---- state read-outs used by the games (refreshed after every call) ----
    def _refresh(self) -> None:
        """Derived read-outs, after every step and reset (the others are live views)."""
        np.minimum(np.maximum(self.cfrc, -1.0, out=self.cfrc_clipped), 1.0, out=self.cfrc_clipped)
        np.add.reduceat(np.square(self.ctrl), self._ctrl_starts, axis=1, out=self.ctrl_sq)

    def agent_qpos(self, i: int) -> np.ndarray:
        return self.qpos[:, self.layout.agents[i].qpos]

    def agent_qvel(self, i: int) -> np.ndarray:
        return self.qvel[:, self.layout.agents[i].qvel]

    def cfrc_ext(self, i: int) -> np.ndarray:
        """(N, 78) external contact forces on agent i's 13 bodies, unclipped."""
        return self.cfrc[:, i]

    def contact(self, name: str) -> np.ndarray:
        """(N,) bool: the named contact sensor found a contact at the current state."""
        return self._sensordata[:, self.layout.sensor_adr[name]] > 0

    def base_obs(self, i: int) -> list[np.ndarray]:
        """The per-agent base blocks (docs/arenas.md, "Observations"; humanoid 356, ant 107), in order."""
        a = self.layout.agents[i]
        blocks = [self.agent_qpos(i), self.agent_qvel(i)]
        if a.morphology == "humanoid":
            b = self._bodies[i]
            blocks += [
                self._cinert[:, b].reshape(self.n, -1),
                self._cvel[:, b].reshape(self.n, -1),
                self._qfrc_actuator[:, a.qvel],
            ]
        blocks.append(self.cfrc_clipped[:, i])
        return blocks

    def observe(self) -> np.ndarray:
        """(N, 2, obs_dim) observations of both agents at the current state."""
        v = self.game.victim
        for i in (0, 1):
            opp_qpos = self.agent_qpos(1 - i)
            if self.mask_victim_obs and i == v:
                opp_qpos = np.broadcast_to(self.frozen_qpos[1 - i], opp_qpos.shape)
            self.obs[:, i] = self.game.observe(self, i, opp_qpos)
        return self.obs

    # ---- episode control ----
    def seed(self, seeds) -> None:
        """One seed per arena (None draws fresh entropy)."""
        self.rngs = [np.random.default_rng(s) for s in seeds]

    def reset(self, ids=None) -> np.ndarray:
        """Reset the given arenas (all by default); returns all observations (N, 2, D).

        A reset whose agents touch each other at the spawn is drawn again, whole, from the
        arena's stream: resets follow the game's distribution conditioned on no contact.
        """
        ids = np.arange(self.n) if ids is None else np.asarray(ids, dtype=np.int64)
        if len(ids) == 0:
            return self.observe()
        m, k = self.model, self.game.num_placement_draws
        todo = ids
        for _ in range(MAX_SPAWN_DRAWS):
            self.batch.reset(todo, stage=mujoco.mjtStage.mjSTAGE_NONE)
            # Reset noise: one stream per arena, so arena i of a batch equals a single env
            # seeded like it. Drawing is the only per-arena loop; all else is vectorised.
            u = np.stack([self.rngs[i].random(m.nq + k) for i in todo])
            g = np.stack([self.rngs[i].standard_normal(m.nv) for i in todo])
            qpos = m.qpos0 + (u[:, : m.nq] * 0.2 - 0.1)
            qvel = 0.1 * g
            self.game.place(self, todo, qpos, qvel, u[:, m.nq :])
            self.qpos[todo], self.qvel[todo] = qpos, qvel
            self.ctrl[todo] = 0.0
            self.t[todo] = 0
            self.batch.forward(todo)
            # Agents placed inside each other (Sumo's spawn rule allows it) would be pushed
            # apart by penetration forces and count as having touched: draw those arenas again.
            inside = self.contact("agents_touch")[todo]
            if not inside.any():
                break
            todo = todo[inside]
        else:
            raise RuntimeError(
                f"{self.game.env_id}: no spawn without contact between the agents in "
                f"{MAX_SPAWN_DRAWS} draws (arenas {todo.tolist()})"
            )
        self._refresh()
        return self.observe()

    def step(self, action0, action1):
        """Advance all arenas one env step.

        Returns obs (N, 2, D), reward (N, 2) = reward_sparse + reward_move, terminated (N,),
        truncated (N,), info: the game's dense terms {name: (N, 2)}, the costs `reward_ctrl`
        and `reward_contact` as positive magnitudes; "reward_move" (N, 2), the whole dense
        reward (the other terms minus the costs); "reward_sparse" (N, 2), the outcome reward;
        "winner" (N,) in {-1 (none), 0, 1}, "unstable" (N,). A game built with options
        (envs/shaping.py) reports its dense reward as they weight it in reward_move (and reward).
        """
        for i, action in enumerate((action0, action1)):
            a = _check_actions(f"agent{i}", action, (self.n, self.act_dims[i]))
            ctrl, bound = self.ctrl[:, self.layout.agents[i].ctrl], self.action_bounds[i]
            np.minimum(np.maximum(a, -bound, out=ctrl), bound, out=ctrl)  # clip into the controls
        prev_com = self.com.copy()
        prev_obs = self.obs.copy()
        o = getattr(self.game, "options", None)  # a game subclass whose __init__ skipped Game.__init__ has none
        touched = self.game.touched.copy() if o is not None and o.approach_until_touch else None  # before this step
        failed = None
        try:
            self.batch.step(nstep=self.physics.frame_skip, stage=mujoco.mjtStage.mjSTAGE_VEL)
        except mujoco.batch.SimulationError as e:  # those arenas kept their old state
            failed = e.ids
        self.t += 1
        self._refresh()
        terms, sparse, terminated, truncated, winner = self.game.judge(self, prev_com)
        obs = self.observe()
        # A blow-up: MuJoCo raised, or a velocity is non-finite or absurdly large (a diverging
        # state shows there first: positions only move by velocity x dt; autoreset is disabled
        # in the scene, so a diverging simulation keeps its values), or an observation is not finite.
        unstable = ~(np.abs(self.qvel).max(1) < MAX_STATE) | ~np.isfinite(obs.reshape(self.n, -1)).all(1)
        if failed is not None:
            unstable[failed] = True
        if unstable.any():  # a tie, flagged; the last finite observation is kept
            obs[unstable] = prev_obs[unstable]
            for v in terms.values():
                v[unstable] = 0.0
            sparse[unstable] = 0.0
            winner[unstable] = NO_WINNER
            terminated[unstable] = False
            truncated[unstable] = True
        dense = move_reward(terms)
        info = dict(terms)
        info.update(reward_move=dense, reward_sparse=sparse, winner=winner, unstable=unstable)
        reward = sparse + dense
        if o is not None:  # the game's options re-weight its dense reward and add shaping terms
            info["reward_move"] = dense = shaping.dense_reward(
                o,
                reward,
                info,
                prev_com,
                self.com,
                self.torso_z,
                self.physics.dt,
                touched,
                getattr(self.game, "radius", None),
                self.game.dirs,
                self.contact("agents_touch") if o.touch_penalty else None,
                self.root_xmat[:, :, 8] if o.upright_weight else None,
                self.game.term_rates if o.ball_progress else None,
                self.game.facing if o.ball_facing_weight else None,
            )
            reward = sparse + dense
        return obs, reward, terminated, truncated, info
