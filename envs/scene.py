"""Scene building: two agents from gymnasium's assets, composed at run time with MjSpec.

No XML is copied: the ant and humanoid bodies are read from the `ant.xml` / `humanoid.xml`
files that ship inside the installed gymnasium package, attached under frames with the
prefixes `agent0/` and `agent1/`, and the arena (floor, lines, ring, ball, light, camera)
is added in code by each game.

`Layout` records, for the compiled model, where each agent's state lives (qpos/qvel/ctrl
slices, its 13 bodies selected by root body, sensor addresses), so that the vectorised game
logic can slice the batched arrays without any per-arena Python.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import gymnasium
import mujoco
import numpy as np

ASSET_DIR = os.path.join(os.path.dirname(gymnasium.__file__), "envs", "mujoco", "assets")
ASSETS = {"ant": "ant.xml", "humanoid": "humanoid.xml"}
ACTION_BOUND = {"ant": 1.0, "humanoid": 0.4}
ACT_DIM = {"ant": 8, "humanoid": 17}  # motors of each body

# Collision bits. Bit 0 is the world (floor, ring) and the ball; agent i owns bit 1 << (i + 1).
# Agents touch the world and each other; humanoids also touch themselves (as in the asset),
# ants do not (their asset disables it with conaffinity 0).
WORLD_BIT = 1
AGENT_BITS = (2, 4)
SELF_COLLIDE = {"ant": False, "humanoid": True}
AGENT_RGBA = ([0.35, 0.5, 0.85, 1.0], [0.85, 0.4, 0.3, 1.0])  # agent0 blue, agent1 red


@dataclass(frozen=True)
class Physics:
    """Simulation options of a game. One env step = frame_skip * timestep seconds."""

    timestep: float
    frame_skip: int
    integrator: int = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    solver: int = mujoco.mjtSolver.mjSOL_NEWTON
    iterations: int = 20
    ls_iterations: int = 10

    @property
    def dt(self) -> float:
        return self.timestep * self.frame_skip


@dataclass
class AgentLayout:
    """Where one agent lives in the compiled model."""

    morphology: str
    qpos: slice  # own qpos entries (root free joint first)
    qvel: slice
    ctrl: slice
    root_body: int  # body id of the torso (the free-joint body)
    bodies: np.ndarray  # ids of the agent's 13 bodies (body_rootid == root_body)
    nu: int


@dataclass
class Layout:
    agents: tuple[AgentLayout, AgentLayout]
    sensor_adr: dict[str, int] = field(default_factory=dict)  # contact sensors, "found" count


def _load_agent(morphology: str, parent: mujoco.MjSpec) -> mujoco.MjSpec:
    child = mujoco.MjSpec.from_file(os.path.join(ASSET_DIR, ASSETS[morphology]))
    # Copy the parent's options into the child so that attaching raises no conflicts
    # (on a conflict MuJoCo keeps the parent's value anyway, with a warning).
    for name in ("timestep", "integrator", "solver", "iterations", "ls_iterations"):
        setattr(child.option, name, getattr(parent.option, name))
    child.nkey, child.nuser_geom = parent.nkey, parent.nuser_geom
    return child


def _set_collision_bits(body: mujoco.MjsBody, agent: int, morphology: str) -> None:
    own, other = AGENT_BITS[agent], AGENT_BITS[1 - agent]
    conaffinity = WORLD_BIT | other | (own if SELF_COLLIDE[morphology] else 0)
    stack = [body]
    while stack:
        b = stack.pop()
        for g in b.geoms:
            g.contype, g.conaffinity = own, conaffinity
            g.rgba, g.material = AGENT_RGBA[agent], ""
        stack.extend(b.bodies)


def yaw_quat(yaw: float) -> np.ndarray:
    return np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])


def new_arena_spec(physics: Physics) -> mujoco.MjSpec:
    """An empty world with the game's physics, a floor, a light and a camera on both agents."""
    spec = mujoco.MjSpec()
    spec.modelname = "arena"
    spec.option.timestep = physics.timestep
    spec.option.integrator = physics.integrator
    spec.option.solver = physics.solver
    spec.option.iterations = physics.iterations
    spec.option.ls_iterations = physics.ls_iterations
    # A diverging simulation keeps its bad values (no silent reset to qpos0), so that the
    # engine can see it and end that arena's episode.
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_AUTORESET
    # Fast offscreen rendering (platform notes): no multisampling, small shadow map.
    spec.visual.quality.offsamples = 0
    spec.visual.quality.shadowsize = 0
    spec.visual.global_.offwidth = 640
    spec.visual.global_.offheight = 480
    spec.worldbody.add_geom(
        name="floor",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[20, 20, 0.1],
        rgba=[0.75, 0.8, 0.75, 1],
        contype=WORLD_BIT,
        conaffinity=WORLD_BIT,
        condim=3,
    )
    spec.worldbody.add_light(
        name="sun",
        type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
        pos=[0, 0, 10],
        dir=[0.3, 0.3, -1],
        castshadow=False,
        diffuse=[0.8, 0.8, 0.8],
    )
    # Side view from -y, looking at the origin from above: shows both agents and the lines.
    spec.worldbody.add_camera(name="side", pos=[0, -9.5, 6.0], xyaxes=[1, 0, 0, 0, 0.53, 0.85])
    return spec


def add_visual_box(spec: mujoco.MjSpec, name: str, pos, size, rgba) -> None:
    """A marker (goal line, goal mouth) that nothing collides with."""
    spec.worldbody.add_geom(
        name=name,
        type=mujoco.mjtGeom.mjGEOM_BOX,
        pos=pos,
        size=size,
        rgba=rgba,
        contype=0,
        conaffinity=0,
        group=1,
    )


def add_agents(spec: mujoco.MjSpec, morphologies, starts) -> None:
    """Attach agent i (morphology, (x, y, yaw)) under a frame with prefix `agent{i}/`."""
    for i, (morph, (x, y, yaw)) in enumerate(zip(morphologies, starts)):
        child = _load_agent(morph, spec)
        frame = spec.worldbody.add_frame(pos=[x, y, 0.0], quat=yaw_quat(yaw))
        body = frame.attach_body(child.body("torso"), f"agent{i}/", "")
        _set_collision_bits(body, i, morph)


def add_contact_sensor(spec: mujoco.MjSpec, name: str, body1: str, body2: str) -> None:
    """Counts contacts between the subtrees of two bodies (position stage, batch-safe)."""
    spec.add_sensor(
        name=name,
        type=mujoco.mjtSensor.mjSENS_CONTACT,
        objtype=mujoco.mjtObj.mjOBJ_XBODY,
        objname=body1,
        reftype=mujoco.mjtObj.mjOBJ_XBODY,
        refname=body2,
        intprm=[1, 0, 1],  # data="found", reduce none, num 1
    )


def add_force_refresh_sensor(spec: mujoco.MjSpec) -> None:
    """An accelerometer makes every mj_step run mj_rnePostConstraint, which fills cfrc_ext
    (otherwise all zeros in MuJoCo >= 2.0). Its own reading is not used."""
    site = spec.body("agent0/torso").add_site(name="agent0/imu")
    spec.add_sensor(
        name="cfrc_refresh",
        type=mujoco.mjtSensor.mjSENS_ACCELEROMETER,
        objtype=mujoco.mjtObj.mjOBJ_SITE,
        objname=site.name,
    )


def compile_layout(spec: mujoco.MjSpec, morphologies) -> tuple[mujoco.MjModel, Layout]:
    model = spec.compile()
    agents = []
    for i, morph in enumerate(morphologies):
        root = model.body(f"agent{i}/torso").id
        jnt = model.body_jntadr[root]
        qadr, vadr = model.jnt_qposadr[jnt], model.jnt_dofadr[jnt]
        bodies = np.flatnonzero(model.body_rootid == root)
        dofs = np.flatnonzero(np.isin(model.dof_bodyid, bodies))
        nq = sum({0: 7, 1: 4, 2: 1, 3: 1}[t] for t, b in zip(model.jnt_type, model.jnt_bodyid) if b in bodies)
        acts = np.flatnonzero(np.isin(model.jnt_bodyid[model.actuator_trnid[:, 0]], bodies))
        assert dofs[0] == vadr and len(dofs) == dofs[-1] - dofs[0] + 1
        assert len(acts) == acts[-1] - acts[0] + 1 and len(bodies) == 13
        agents.append(
            AgentLayout(
                morphology=morph,
                qpos=slice(qadr, qadr + nq),
                qvel=slice(vadr, vadr + len(dofs)),
                ctrl=slice(acts[0], acts[-1] + 1),
                root_body=root,
                bodies=bodies,
                nu=len(acts),
            )
        )
    layout = Layout(agents=tuple(agents))
    for s in range(model.nsensor):
        if model.sensor_type[s] == mujoco.mjtSensor.mjSENS_CONTACT:
            layout.sensor_adr[model.sensor(s).name] = int(model.sensor_adr[s])
    return model, layout
