"""The colours the cameras show, given to the 3D view.

mjviser draws a primitive geom in its material's flat ``rgba`` when it has a material, ignoring
textures and the geom's own colour. MuJoCo's renderer does otherwise: a geom ``rgba`` set away from
the default takes precedence over the material, and a texture is multiplied by the material's
colour. So the view drew every variant's table white (its colour is the texture: A's wood, D's
green checker) and the lamp's bulb always unlit (the simulator switches it through the geom's
colour). The 3D view is therefore built from a copy of the model in which each primitive geom's
colour is what MuJoCo would show, a texture standing in as its mean colour, and its material
dropped, so mjviser's flat colour is the camera's. The simulator's model, which renders the
training images, is never changed.
"""

from __future__ import annotations

import copy

import mujoco
import numpy as np

DEFAULT_GEOM_RGBA = np.array([0.5, 0.5, 0.5, 1.0])  # MuJoCo's: a geom whose rgba differs overrides its material


def texture_mean_rgb(model: mujoco.MjModel, texid: int) -> np.ndarray:
    """The mean colour (0-1 RGB) of a texture's pixels."""
    channels = int(model.tex_nchannel[texid])
    size = int(model.tex_width[texid]) * int(model.tex_height[texid]) * channels
    start = int(model.tex_adr[texid])
    pixels = model.tex_data[start : start + size].reshape(-1, channels)
    return pixels[:, :3].mean(axis=0) / 255.0


def camera_rgba(model: mujoco.MjModel, geom: int) -> np.ndarray:
    """The colour MuJoCo's renderer gives a geom, a texture counted as its mean colour."""
    rgba = model.geom_rgba[geom]
    mat = int(model.geom_matid[geom])
    if mat < 0 or not np.allclose(rgba, DEFAULT_GEOM_RGBA):
        return rgba.copy()
    mat_rgba = model.mat_rgba[mat].copy()
    texid = int(model.mat_texid[mat, int(mujoco.mjtTextureRole.mjTEXROLE_RGB)])
    if texid >= 0:
        mat_rgba[:3] *= texture_mean_rgb(model, texid)
    return mat_rgba


def _primitives(model: mujoco.MjModel) -> list[int]:
    return [g for g in range(model.ngeom) if model.geom_type[g] != mujoco.mjtGeom.mjGEOM_MESH]


def view_model(model: mujoco.MjModel) -> mujoco.MjModel:
    """A copy of ``model`` for mjviser, with the camera colours of its primitive geoms (see the module doc)."""
    view = copy.copy(model)
    sync_colors(view, model)
    return view


def sync_colors(view: mujoco.MjModel, model: mujoco.MjModel) -> None:
    """Give ``view`` the colours ``model`` renders now (after the lamp switched); mjviser then has to
    rebuild its meshes, in which colours are baked."""
    for geom in _primitives(model):
        view.geom_rgba[geom] = camera_rgba(model, geom)
        view.geom_matid[geom] = -1
