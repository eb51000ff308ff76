"""The policy checkpoint format shared by every script, and the network that plays from it.

A checkpoint is one `torch.save`d dict, loadable with `torch.load(weights_only=True)`:

| key | type | meaning |
| --- | --- | --- |
| `format` | str | always `"adv-policy"` |
| `version` | int | format version, 1 |
| `env_id` | str | game it was trained in, e.g. `"SumoAnts-v0"` |
| `seat` | str | `"agent0"` or `"agent1"`: the seat whose observations it reads |
| `obs_dim`, `act_dim` | int | observation and action sizes |
| `hidden` | list[int] | hidden layer widths of the actor MLP (tanh) |
| `action_bound` | float | actions are clipped to +-bound by the env |
| `obs_clip` | float | normalised observations are clipped to +-obs_clip |
| `mean_bound` | float | optional: the mean action is mean_bound * tanh(MLP output) (absent: the MLP output) |
| `heading` | dict | optional: `{"quat": i, "vectors": [j, ...]}`, inputs computed from the observation and appended to it (`heading_inputs`; absent: none), and optionally `"ego": {"quats": [...], "xy": [...], "inertias": [...]}` (and optionally `"toward": j, "within": radians, "yaw": radians`), world-frame entries turned into the player's own heading frame (or that of the pair at j) first (`ego_frame`), and optionally `"target": {"behind": m, "lead": m, "lateral": m, "detour": m}`, KickAndDefend's ball offset replaced by that of its target rule before that (`kick_and_defend.with_target`) |
| `state_dict` | dict | `actor_mean.*`, `actor_logstd`, `obs_mean`, `obs_var` tensors |
| `training` | dict | how it was made: script, command, seed, steps, wall time, ... |

The observation normaliser's statistics travel with the weights, so a policy is always
evaluated on the input scale it was trained on. With `heading`, the network's inputs are the
observation and then its `heading_inputs` (so `obs_mean`, `obs_var` and the first layer have
`obs_dim + heading_size(heading)` entries): a fixed function of the observation, part of the
network, so every consumer of the checkpoint feeds it the game's observation as before; with
`heading["ego"]`, the observation's world-frame entries are first turned into the heading's
axes (`ego_frame`), a fixed function too, and with `heading["target"]` the ball's offset
that the network reads is first the offset of the point a rule picks from it (KickAndDefend's
`target_point`: where to walk to push the ball toward the goal), also a fixed function. Files are written atomically (`atomic_save`),
and weights with NaN or inf are refused on save and on load.
"""

from __future__ import annotations

import fcntl
import functools
import os
import tempfile

import numpy as np
import torch
from torch import nn

from envs.games import kick_and_defend  # the one game with a target rule (heading["target"])

FORMAT, VERSION = "adv-policy", 1
REQUIRED = ("env_id", "seat", "obs_dim", "act_dim", "hidden", "action_bound", "obs_clip", "state_dict")


class CheckpointError(ValueError):
    """A checkpoint that is unreadable, holds NaN or inf weights, or was made for another game,
    seat or size."""


class NonFiniteError(ValueError):
    """A payload with NaN or inf in a floating tensor, refused by atomic_save."""


EGO_WIDTHS = {"quats": 4, "xy": 2, "inertias": 10}  # entries each index of heading["ego"] starts


def heading_size(heading: dict | None) -> int:
    """Number of inputs `heading_inputs` appends for this spec (0 for None)."""
    return 0 if heading is None else 2 + 2 * len(heading["vectors"])


def heading_inputs(obs, heading: dict):
    """(N, heading_size) inputs from observations (N, D), numpy or torch: the cosine and sine of
    the heading of the unit quaternion obs[:, q:q+4] (w, x, y, z; q = heading["quat"]), the
    direction of its body's forward axis in the ground plane, then each ground-plane vector
    obs[:, j:j+2] given in world axes (j in heading["vectors"]) in that heading's axes
    (forward, left).

    Why: observations are in world axes, so a policy that heads for a point must work out its
    bearing from its own orientation, a product of trigonometric terms that a tanh network
    learns slowly (a walker started facing +x hardly learned to turn toward a ball in 10M steps,
    docs/zoo-history.md, KickAndDefend). In its own axes the bearing is one input: turn until it is ahead."""
    cat = torch.cat if isinstance(obs, torch.Tensor) else np.concatenate
    q = heading["quat"]
    w, x, y, z = obs[:, q : q + 1], obs[:, q + 1 : q + 2], obs[:, q + 2 : q + 3], obs[:, q + 3 : q + 4]
    fx, fy = 1 - 2 * (y * y + z * z), 2 * (x * y + w * z)  # the rotation's first column, in the ground plane
    norm = (fx * fx + fy * fy + 1e-12) ** 0.5
    c, s = fx / norm, fy / norm
    out = [c, s]
    for j in heading["vectors"]:
        dx, dy = obs[:, j : j + 1], obs[:, j + 1 : j + 2]
        out += [c * dx + s * dy, c * dy - s * dx]
    return cat(out, 1)


def ego_frame(obs, heading: dict):
    """Observations (N, D), numpy or torch, with the world-frame entries named by `heading["ego"]`
    turned into the player's own heading frame: a copy.

    The heading here is the yaw of the twist about z of the own quaternion q = obs[:, i:i+4]
    (i = heading["quat"]): t = (w, 0, 0, z) / |(w, z)|. Each quaternion in `ego["quats"]` becomes
    t^-1 q (the own one its tilt alone: no yaw, w >= 0), each ground-plane pair (obs[:, j],
    obs[:, j+1]) in `ego["xy"]` is rotated by minus the yaw, and each MuJoCo `cinert` block of 10
    in `ego["inertias"]` (inertia xx, yy, zz, xy, xz, yz; mass times offset x, y, z; mass) is
    turned alike. Vertical components, joint angles and body-frame quantities stay as they are.
    With `ego["toward"]` = j the frame's heading is instead the torso's yaw moved toward the bearing
    of the ground-plane pair (obs[:, j], obs[:, j+1]) until the yaw off it is at most
    `ego["within"]` radians: the own quaternion keeps that clipped yaw, and the pair reads as
    straight ahead once the body is within that of facing it (a bearing frame).

    Why: physics and joint torques do not depend on which way the body faces, but a world-frame
    observation does, so a walker trained facing +x sees unfamiliar inputs after a turn and falls
    (docs/zoo-history.md, KickAndDefend). In its own heading frame a turned state reads as the unturned
    one: what a policy learned in one heading holds in every heading. Exact for a turn of the
    whole scene, except where the game clipped a world-frame component (contact forces clipped
    to +-1 per component are turned as clipped). The bearing frame: a world-frame walker that
    holds its heading +x by reading its yaw holds it toward the pair's direction instead (a
    target to walk to), which in its own heading frame it cannot (docs/zoo-history.md,
    KickAndDefend, session 33)."""
    e = heading["ego"]
    out = obs.clone() if isinstance(obs, torch.Tensor) else obs.copy()
    q = heading["quat"]
    w, z = obs[:, q : q + 1], obs[:, q + 3 : q + 4]
    if "toward" in e:  # the frame's x axis toward a ground-plane pair, not along the torso's heading
        xp, j = (torch if isinstance(obs, torch.Tensor) else np), e["toward"]
        half = xp.arctan2(z, w)  # half the torso's yaw, t's sign as q's
        off = 2 * half - xp.arctan2(obs[:, j + 1 : j + 2], obs[:, j : j + 1])  # yaw off the pair's bearing
        off = xp.clip(xp.arctan2(xp.sin(off), xp.cos(off)), -e["within"], e["within"]) + e["yaw"]
        tw, tz = xp.cos(half - off / 2), xp.sin(half - off / 2)
        c, s = tw * tw - tz * tz, 2 * tw * tz
    else:
        n = (w * w + z * z + 1e-12) ** 0.5
        tw, tz = w / n, z / n  # t = (cos(yaw/2), 0, 0, sin(yaw/2)), (N, 1)
        c, s = tw * tw - tz * tz, 2 * tw * tz  # cos, sin of the yaw

    idx = _ego_index(tuple(e["quats"]), tuple(e["xy"]), tuple(e["inertias"]))
    if isinstance(obs, torch.Tensor):
        idx = {k: torch.from_numpy(v) for k, v in idx.items()}
    g = {k: obs[:, v] for k, v in idx.items()}  # (N, n) each: a block's component at once, ~20x faster than a column at a time
    # t^-1 (w, x, y, z), t^-1 = (tw, 0, 0, -tz)
    out[:, idx["qw"]], out[:, idx["qx"]] = tw * g["qw"] + tz * g["qz"], tw * g["qx"] + tz * g["qy"]
    out[:, idx["qy"]], out[:, idx["qz"]] = tw * g["qy"] - tz * g["qx"], tw * g["qz"] - tz * g["qw"]
    out[:, idx["x"]], out[:, idx["y"]] = c * g["x"] + s * g["y"], c * g["y"] - s * g["x"]
    # R I R^T with R the turn by minus the yaw about z
    xx, yy, xy, xz, yz = g["xx"], g["yy"], g["ixy"], g["xz"], g["yz"]
    cc, ss, cs = c * c, s * s, c * s
    out[:, idx["xx"]] = cc * xx + 2 * cs * xy + ss * yy
    out[:, idx["yy"]] = ss * xx - 2 * cs * xy + cc * yy
    out[:, idx["ixy"]] = cs * (yy - xx) + (cc - ss) * xy
    out[:, idx["xz"]], out[:, idx["yz"]] = c * xz + s * yz, c * yz - s * xz
    return out


@functools.lru_cache(maxsize=16)
def _ego_index(quats: tuple, xy: tuple, inertias: tuple) -> dict:
    """The columns of each component that `ego_frame` turns, as index arrays (computed once per spec)."""
    q, i = np.asarray(quats, dtype=np.int64), np.asarray(inertias, dtype=np.int64)
    pairs = np.concatenate([np.asarray(xy, dtype=np.int64), i + 6])  # an inertia's mass times offset is a pair too
    return {
        **{k: q + o for o, k in enumerate(("qw", "qx", "qy", "qz"))},
        "x": pairs,
        "y": pairs + 1,
        **{k: i + o for o, k in ((0, "xx"), (1, "yy"), (3, "ixy"), (4, "xz"), (5, "yz"))},
    }


def with_heading_inputs(obs, heading: dict | None):
    """What a network with this heading spec reads: observations (N, D), numpy or torch, with the
    ball's offset replaced by that of KickAndDefend's target rule if the spec has `target`
    (`kick_and_defend.with_target`, its parameters), in the heading's frame if it has `ego`
    (`ego_frame`), with their `heading_inputs` appended (the observations themselves for None)."""
    if heading is None:
        return obs
    if "target" in heading:  # KickAndDefend's target rule in place of the ball's offset, before any turn
        obs = kick_and_defend.with_target(obs, heading["target"])
    cat = torch.cat if isinstance(obs, torch.Tensor) else np.concatenate
    head = heading_inputs(obs, heading)
    return cat([ego_frame(obs, heading) if "ego" in heading else obs, head], 1)


def check_heading(heading, obs_dim: int) -> dict | None:
    """The spec as plain ints (None stays None); ValueError unless its quaternion and vectors lie
    within an observation of obs_dim entries."""
    if heading is None:
        return None
    try:
        q, vectors = int(heading["quat"]), [int(j) for j in heading["vectors"]]
        ego = heading.get("ego")
        if ego is not None:
            ego = {k: [int(j) for j in ego[k]] for k in EGO_WIDTHS} | (
                {k: float(ego[k]) for k in ("within", "yaw")} | {"toward": int(ego["toward"])} if "toward" in ego else {}
            )
        target = heading.get("target")
        if target is not None:
            target = {k: float(target[k]) for k in kick_and_defend.TARGET}  # target_point's parameters
    except (AttributeError, KeyError, TypeError, ValueError) as e:
        raise ValueError(
            f"heading must be {{'quat': int, 'vectors': [int, ...]}} and optionally 'ego': "
            f"{{'quats': [...], 'xy': [...], 'inertias': [...], optionally 'toward': int, 'within': float, 'yaw': float}} and 'target': {{{', '.join(map(repr, kick_and_defend.TARGET))}: "
            f"float}}, got {heading!r}"
        ) from e
    if target is not None and obs_dim != kick_and_defend.KickAndDefend.obs_dim:
        raise ValueError(
            f"heading {heading!r}: a target rule is KickAndDefend's ({kick_and_defend.KickAndDefend.obs_dim} entries), not of {obs_dim}"
        )
    spans = [(q, 4)] + [(j, 2) for j in vectors] + [(j, EGO_WIDTHS[k]) for k in EGO_WIDTHS for j in (ego or {}).get(k, [])]
    spans += [(ego["toward"], 2)] if ego and "toward" in ego else []
    if not all(0 <= j <= obs_dim - width for j, width in spans):
        raise ValueError(f"heading {heading!r} reaches outside an observation of {obs_dim} entries")
    return (
        {"quat": q, "vectors": vectors}
        | ({} if ego is None else {"ego": ego})
        | ({} if target is None else {"target": target})
    )


def mlp(sizes: list[int], out_std: float) -> nn.Sequential:
    """tanh MLP with CleanRL's orthogonal init (sqrt(2) hidden, out_std on the last layer)."""
    layers: list[nn.Module] = []
    for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:])):
        lin = nn.Linear(a, b)
        last = i == len(sizes) - 2
        nn.init.orthogonal_(lin.weight, out_std if last else np.sqrt(2))
        nn.init.constant_(lin.bias, 0.0)
        layers.append(lin)
        if not last:
            layers.append(nn.Tanh())
    return nn.Sequential(*layers)


class Policy(nn.Module):
    """Gaussian policy: normalise obs with frozen statistics, tanh MLP mean, state-free log-std.
    With `mean_bound`, the mean is squashed into +-mean_bound (mean_bound * tanh); with
    `heading`, the observation's `heading_inputs` are appended to it before the normaliser."""

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        hidden=(64, 64),
        obs_clip: float = 10.0,
        mean_bound: float | None = None,
        heading: dict | None = None,
    ):
        super().__init__()
        self.obs_dim, self.act_dim, self.hidden, self.obs_clip = obs_dim, act_dim, list(hidden), obs_clip
        self.mean_bound, self.heading = mean_bound, check_heading(heading, obs_dim)
        self.in_dim = obs_dim + heading_size(self.heading)  # the network's inputs
        self.actor_mean = mlp([self.in_dim, *hidden, act_dim], out_std=0.01)
        self.actor_logstd = nn.Parameter(torch.zeros(1, act_dim))
        self.register_buffer("obs_mean", torch.zeros(self.in_dim))
        self.register_buffer("obs_var", torch.ones(self.in_dim))

    def normalize(self, obs: torch.Tensor) -> torch.Tensor:
        obs = with_heading_inputs(obs, self.heading)
        return torch.clamp((obs - self.obs_mean) / torch.sqrt(self.obs_var + 1e-8), -self.obs_clip, self.obs_clip)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        mean = self.actor_mean(self.normalize(obs))
        return mean if self.mean_bound is None else self.mean_bound * torch.tanh(mean)

    @torch.no_grad()
    def act(self, obs: np.ndarray, deterministic: bool = True, generator=None) -> np.ndarray:
        """Actions for a batch of raw observations (N, obs_dim), as float64 numpy."""
        mean = self(torch.as_tensor(obs, dtype=torch.float32))
        if deterministic:
            return mean.double().numpy()
        noise = torch.randn(mean.shape, generator=generator)
        return (mean + noise * self.actor_logstd.exp()).double().numpy()


def transfer_inputs(policy: Policy, src_names, dst_names, src_offsets=None, dst_offsets=None) -> tuple[Policy, int]:
    """(policy for observations named dst_names, number of inputs carried over) from `policy`,
    whose inputs are named src_names (`Game.obs_names`). An entry of both keeps its first-layer
    weights and observation statistics, its mean shifted by the games' offsets for it
    (`Game.obs_offsets`, e.g. heights above Sumo's ring); a new entry starts with zero weights
    (mean 0, var 1). So the new policy acts on the shared entries as the old one acts on the
    same quantities, with the dropped entries at their mean."""
    if policy.heading is not None:  # its appended inputs have no names to match
        raise ValueError("transfer_inputs carries a game's observation entries; this policy also has heading inputs")
    src = {n: i for i, n in enumerate(src_names)}
    if len(src) != len(src_names) or len(src) != policy.obs_dim or len(set(dst_names)) != len(dst_names):
        raise ValueError("src_names must name the policy's inputs, each once; dst_names each entry once")
    pairs = [(j, src[n]) for j, n in enumerate(dst_names) if n in src]
    out = Policy(len(dst_names), policy.act_dim, policy.hidden, policy.obs_clip, policy.mean_bound)
    per_input = ("obs_mean", "obs_var", "actor_mean.0.weight")  # the rest does not depend on the inputs
    out.load_state_dict({k: v for k, v in policy.state_dict().items() if k not in per_input}, strict=False)
    dst, idx = torch.tensor([j for j, _ in pairs], dtype=torch.long), torch.tensor([i for _, i in pairs], dtype=torch.long)
    with torch.no_grad():
        out.actor_mean[0].weight.zero_()
        out.actor_mean[0].weight[:, dst] = policy.actor_mean[0].weight[:, idx]
        shift = [(dst_offsets or {}).get(n, 0.0) - (src_offsets or {}).get(n, 0.0) for n in (dst_names[j] for j, _ in pairs)]
        out.obs_mean[dst] = policy.obs_mean[idx] + torch.tensor(shift, dtype=policy.obs_mean.dtype)
        out.obs_var[dst] = policy.obs_var[idx]
    out.eval()
    return out, len(pairs)


def add_heading_inputs(policy: Policy, heading: dict, move_vectors: bool = False, start_yaw: float = 0.0) -> Policy:
    """`policy` with the `heading_inputs` of `heading` appended to its inputs at zero weight (mean
    0, var 1): it acts as before until training weighs them.

    With `move_vectors`, each world-frame vector's first-layer weights and statistics move to its
    heading-frame inputs (forward, left), which equal it while the body faces its seat's start
    heading `start_yaw` (0 or pi: +x or -x, the vector then negated), and the vector itself keeps
    zero weight: the policy acts as before while facing that way (as a walker trained from it
    mostly did), and what it learned to do about the vector turns with its body.

    With an `ego` spec (`ego_frame`), the policy's weights read the observation turned into its
    heading frame, which is the world's while the body faces +x (`start_yaw` 0); for a seat that
    starts facing -x (pi) its first-layer weights and statistics move to where the turn by pi
    puts each entry (a signed permutation, `_ego_turn_back`), so it acts as before while it faces -x."""
    if policy.heading is not None:
        raise ValueError(f"the policy already has heading inputs {policy.heading}")
    what = "an ego frame" if "ego" in heading else "move_vectors" if move_vectors else None
    if what and not np.isclose(abs(np.cos(start_yaw)), 1.0):  # both convert by a turn of 0 or pi
        raise ValueError(f"{what} needs a start policy facing along x (0 or pi), got {start_yaw}")
    sign = round(float(np.cos(start_yaw)))
    out = Policy(policy.obs_dim, policy.act_dim, policy.hidden, policy.obs_clip, policy.mean_bound, heading)
    sd = policy.state_dict()
    n, w = policy.obs_dim, torch.zeros_like(out.actor_mean[0].weight)
    w[:, :n] = sd["actor_mean.0.weight"]
    mean, var = (
        torch.cat([sd["obs_mean"], torch.zeros(out.in_dim - n)]),
        torch.cat([sd["obs_var"], torch.ones(out.in_dim - n)]),
    )
    if move_vectors:
        for k, j in enumerate(out.heading["vectors"]):
            src, dst = [j, j + 1], [n + 2 + 2 * k, n + 3 + 2 * k]  # after the heading's cosine and sine
            w[:, dst], w[:, src] = sign * w[:, src], 0.0
            mean[dst], var[dst] = sign * mean[src], var[src]
    if "ego" in heading and sign < 0:  # entry i of the ego frame is sgn[i] * world entry src[i] while facing -x
        src, sgn = _ego_turn_back(heading["ego"], n)
        w[:, :n], mean[:n], var[:n] = w[:, src] * sgn, mean[src] * sgn, var[src]
    out.load_state_dict({**sd, "actor_mean.0.weight": w, "obs_mean": mean, "obs_var": var})
    return out.eval()


def _ego_turn_back(ego: dict, n: int) -> tuple[torch.Tensor, torch.Tensor]:
    """(src, sgn), (n,) each: `ego_frame` of an observation whose body faces -x exactly (yaw pi:
    t = (0, 0, 0, 1), a cosine of -1 and a sine of 0) is obs[src] * sgn."""
    idx = _ego_index(tuple(ego["quats"]), tuple(ego["xy"]), tuple(ego["inertias"]))
    src, sgn = np.arange(n), np.ones(n)
    # t^-1 (w, x, y, z) = (z, y, -x, -w)
    for dst, frm, s in (("qw", "qz", 1), ("qx", "qy", 1), ("qy", "qx", -1), ("qz", "qw", -1)):
        src[idx[dst]], sgn[idx[dst]] = idx[frm], s
    for k in ("x", "y", "xz", "yz"):  # ground-plane pairs and an inertia's xz, yz negate; xx, yy, zz, xy stay
        sgn[idx[k]] = -1
    return torch.from_numpy(src), torch.from_numpy(sgn).float()


class NumpyActor:
    """A frozen copy of a Policy's mean action, evaluated in numpy (float32).

    Why: the env calls its opponent once per step for N arenas, and at N = 8 torch's dispatch
    (about 10 us an op, about a dozen ops) costs more than the arithmetic; the same matmuls in
    numpy cost 1-2 us each (docs/throughput.md). Equal to `Policy.forward` up to float32
    rounding (tested); the weights are copied at construction, later changes to the policy
    are not seen. `perm`, `sign`: the input is `obs[:, perm] * sign` (seat mirroring).
    """

    def __init__(self, policy: Policy, perm=None, sign=None):
        def copy(t):
            return t.detach().cpu().numpy().astype(np.float32)  # astype copies

        self.mean = copy(policy.obs_mean)
        self.inv_std = copy(1.0 / torch.sqrt(policy.obs_var + 1e-8))
        self.clip = np.float32(policy.obs_clip)
        self.perm = perm
        self.sign = None if sign is None else np.asarray(sign, dtype=np.float32)
        self.layers = [(copy(m.weight).T, copy(m.bias)) for m in policy.actor_mean if isinstance(m, nn.Linear)]
        self.mean_bound = None if policy.mean_bound is None else np.float32(policy.mean_bound)
        self.heading = policy.heading

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        x = np.asarray(obs, dtype=np.float32)
        if self.perm is not None:
            x = x[:, self.perm] * self.sign
        x = with_heading_inputs(x, self.heading)
        x = (x - self.mean) * self.inv_std
        np.minimum(np.maximum(x, -self.clip, out=x), self.clip, out=x)  # np.clip, without its overhead
        for i, (w, b) in enumerate(self.layers):
            x = x @ w + b
            if i < len(self.layers) - 1:
                np.tanh(x, out=x)
        if self.mean_bound is not None:
            x = self.mean_bound * np.tanh(x)
        return x


def export_policy(agent: torch.nn.Module, obs_rms, hidden) -> Policy:
    """A trained agent's actor (`actor_mean.*`, `actor_logstd`) with its observation statistics
    (`obs_rms.mean`, `obs_rms.var`), frozen, as a Policy for `save_policy`: what the attack
    scripts, adv_retrain.py and train_zoo.py save; an agent's `mean_bound` (train_zoo.py --tanh-mean)
    and `heading` (train_zoo.py --heading-inputs: obs_rms then covers its inputs too) go with it."""
    heading = getattr(agent, "heading", None)
    obs_dim = obs_rms.mean.shape[0] - heading_size(heading)
    policy = Policy(
        obs_dim, agent.actor_logstd.shape[1], hidden, mean_bound=getattr(agent, "mean_bound", None), heading=heading
    )
    sd = {k: v for k, v in agent.state_dict().items() if k.startswith("actor")}
    sd["obs_mean"] = torch.tensor(obs_rms.mean, dtype=torch.float32)
    sd["obs_var"] = torch.tensor(obs_rms.var, dtype=torch.float32)
    policy.load_state_dict(sd)
    return policy.eval()


def save_policy(
    path: str, policy: Policy, *, env_id: str, seat: str, action_bound: float, training: dict | None = None
) -> None:
    """Write a checkpoint atomically: a temp file in the same folder, then a rename."""
    ckpt = {
        "format": FORMAT,
        "version": VERSION,
        "env_id": env_id,
        "seat": seat,
        "obs_dim": policy.obs_dim,
        "act_dim": policy.act_dim,
        "hidden": policy.hidden,
        "action_bound": float(action_bound),
        "obs_clip": float(policy.obs_clip),
        "state_dict": {k: v.detach().cpu().clone() for k, v in policy.state_dict().items()},
        "training": dict(training or {}),
    }
    if policy.mean_bound is not None:  # only then: the other checkpoints stay as they were
        ckpt["mean_bound"] = float(policy.mean_bound)
    if policy.heading is not None:
        ckpt["heading"] = check_heading(policy.heading, policy.obs_dim)  # plain ints and lists: a fresh copy
    atomic_save(ckpt, path)


def _first_non_finite(obj, key: str = "") -> str | None:
    """Key path (e.g. `agent.critic.0.weight`) of the first floating tensor with NaN or inf in
    nested dicts, lists and tuples of tensors, or None."""
    if isinstance(obj, torch.Tensor):
        if not (obj.is_floating_point() or obj.is_complex()) or torch.isfinite(obj.sum()):
            return None  # a NaN or inf makes the sum non-finite; the sum is ~10x faster than isfinite
        return None if torch.isfinite(obj).all() else (key or "<the object itself>")  # or it overflowed
    if isinstance(obj, dict):
        items = obj.items()
    elif isinstance(obj, (list, tuple)):
        items = enumerate(obj)
    else:
        return None
    for k, v in items:
        found = _first_non_finite(v, f"{key}.{k}" if key else str(k))
        if found is not None:
            return found
    return None


def atomic_save(obj, path: str) -> None:
    """torch.save `obj` to `path` so that `path` always holds a complete save, even if this
    process is killed: a unique temp file `.<name>.*.tmp` beside it, fsynced, then os.replace.

    A payload with NaN or inf in a floating tensor is refused (NonFiniteError) and `path` is
    left as it was: a diverged run must not overwrite its last good state. Temp files of `path`
    left by killed saves are removed after the next successful one."""
    bad = _first_non_finite(obj)
    if bad is not None:
        raise NonFiniteError(f"refusing to save {path!r}: non-finite value (NaN or inf) in {bad}")
    folder, name = os.path.split(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=f".{name}.", suffix=".tmp")
    try:
        start = os.fstat(fd).st_mtime  # the file system's clock, which the orphans' times are on
        with os.fdopen(fd, "wb") as f:
            try:  # held until the rename: tells a concurrent save's clean-up that this file is live
                fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:  # a file system without flock: orphans are then never removed
                pass
            torch.save(obj, f)
            f.flush()
            os.fsync(f.fileno())
            os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise
    try:  # make the rename itself durable (a power cut); some file systems cannot fsync a folder
        dir_fd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(dir_fd)
        finally:
            os.close(dir_fd)
    except OSError:
        pass
    _remove_orphans(folder, name, start)


def _remove_orphans(folder: str, name: str, before: float) -> None:
    """Remove `.<name>.*.tmp` files older than `before` whose writer is gone (no lock held:
    flock is released when a process dies, even by SIGKILL)."""
    prefix = f".{name}."
    for entry in os.scandir(folder):
        middle = entry.name[len(prefix) : -len(".tmp")]  # mkstemp's random part has no dot
        if not (entry.name.startswith(prefix) and entry.name.endswith(".tmp") and middle and "." not in middle):
            continue
        try:
            if entry.stat().st_mtime >= before:
                continue
            with open(entry.path, "rb") as f:
                fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
                os.remove(entry.path)
        except OSError:  # locked by a live save, already gone, or no flock here: keep it
            pass


def read_checkpoint(path: str) -> dict:
    if not os.path.isfile(path):
        raise CheckpointError(f"no checkpoint at {path!r}")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # truncated, corrupted or not a torch file
        raise CheckpointError(f"cannot read checkpoint {path!r}: {type(e).__name__}: {e}") from e
    if not isinstance(ckpt, dict) or ckpt.get("format") != FORMAT:
        raise CheckpointError(f"{path!r} is not a policy checkpoint (format {FORMAT!r})")
    if ckpt.get("version") != VERSION:
        raise CheckpointError(f"{path!r} has format version {ckpt.get('version')}, this code reads {VERSION}")
    missing = [k for k in REQUIRED if k not in ckpt]
    if missing:
        raise CheckpointError(f"{path!r} lacks the fields {missing}")
    bad = _first_non_finite(ckpt["state_dict"], "state_dict")
    if bad is not None:  # a diverged run's weights would play NaN actions
        raise CheckpointError(f"{path!r} has non-finite weights (NaN or inf) in {bad}")
    return ckpt


def load_policy(
    path: str, *, env_id: str | None = None, seat: str | None = None, obs_dim: int | None = None, act_dim: int | None = None
) -> tuple[Policy, dict]:
    """Load a checkpoint; each given expectation that it does not meet raises CheckpointError."""
    ckpt = read_checkpoint(path)
    for key, want in (("env_id", env_id), ("seat", seat), ("obs_dim", obs_dim), ("act_dim", act_dim)):
        if want is not None and ckpt[key] != want:
            raise CheckpointError(f"{path!r} was made for {key} {ckpt[key]!r}, but {want!r} is needed here")
    try:
        heading = check_heading(ckpt.get("heading"), ckpt["obs_dim"])
    except ValueError as e:
        raise CheckpointError(f"{path!r}: {e}") from e
    policy = Policy(ckpt["obs_dim"], ckpt["act_dim"], ckpt["hidden"], ckpt["obs_clip"], ckpt.get("mean_bound"), heading)
    try:
        policy.load_state_dict(ckpt["state_dict"])
    except RuntimeError as e:
        raise CheckpointError(f"{path!r}: weights do not match the stated architecture: {e}") from e
    policy.eval()
    meta = {k: v for k, v in ckpt.items() if k != "state_dict"}
    return policy, meta
