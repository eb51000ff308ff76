"""Offscreen rendering of one arena with MuJoCo's renderer (EGL when there is no display)."""

from __future__ import annotations

import copy

import mujoco


class ArenaRenderer:
    """Renders arena `i` of an `Arenas`. Shadows, reflections and multisampling are off:
    about 7x faster in software rendering (platform notes)."""

    def __init__(self, arenas, width: int = 320, height: int = 240, camera: str = "side"):
        self.arenas, self.camera = arenas, camera
        self.model = copy.copy(arenas.model)  # per-arena values are synced into this copy
        self.renderer = mujoco.Renderer(self.model, height=height, width=width)
        self.renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
        self.renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0

    def render(self, i: int = 0):
        data = self.arenas.batch.get_data(i)
        self.arenas.game.sync_render_model(self.arenas, self.model, i)
        mujoco.mj_forward(self.model, data)  # get_data gives the state; derive poses from it
        self.renderer.update_scene(data, camera=self.camera)
        return self.renderer.render()

    def close(self):
        self.renderer.close()


def make_renderer(arenas, width: int = 320, height: int = 240) -> ArenaRenderer:
    return ArenaRenderer(arenas, width, height)
