"""Pictures of the cart-pole: MuJoCo's own renderer where OpenGL is available, else a
matplotlib drawing of the same geometry.

MuJoCo picks its OpenGL backend when it is first imported, from $MUJOCO_GL: a headless
machine needs ``egl`` (or ``osmesa``) set before anything imports mujoco. Without a
working context `render_frames` falls back to `draw_frames`, and says which it used.
"""
from __future__ import annotations

import io

import mujoco
import numpy as np

from tasks import cartpole

RAIL_HALF_LENGTH = 1.8  # the slider's range in cartpole.xml
POLE_LENGTH = 1.0


def mujoco_frames(qpos_sequence, width: int = 320, height: int = 240,
                  camera: str = "fixed") -> list[np.ndarray]:
    """RGB frames (height, width, 3) of the model at each qpos (slider, hinge)."""
    model = cartpole.load_model()
    data = mujoco.MjData(model)
    renderer = mujoco.Renderer(model, height, width)
    try:
        frames = []
        for qpos in qpos_sequence:
            data.qpos[:] = qpos
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, camera=camera)
            frames.append(renderer.render().copy())
        return frames
    finally:
        renderer.close()


def draw_frames(qpos_sequence, width: int = 320, height: int = 240) -> list[np.ndarray]:
    """The same scene drawn with matplotlib: rail, cart and pole, from qpos alone."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    dpi = 80
    fig, ax = plt.subplots(figsize=(width / dpi, height / dpi), dpi=dpi)
    frames = []
    try:
        for slider, hinge in qpos_sequence:
            ax.clear()
            ax.set_xlim(-2.2, 2.2)
            ax.set_ylim(-1.3, 1.3)
            ax.set_aspect("equal")
            ax.axis("off")
            ax.plot([-RAIL_HALF_LENGTH, RAIL_HALF_LENGTH], [0, 0], color="0.5", lw=3)
            ax.add_patch(plt.Rectangle((slider - 0.2, -0.1), 0.4, 0.2, color="tab:orange"))
            # Hinge angle 0 is upright; the hinge turns about +y, taking +z towards +x.
            tip = (slider + POLE_LENGTH * np.sin(hinge), POLE_LENGTH * np.cos(hinge))
            ax.plot([slider, tip[0]], [0, tip[1]], color="tab:brown", lw=5,
                    solid_capstyle="round")
            fig.canvas.draw()
            frames.append(np.asarray(fig.canvas.buffer_rgba())[..., :3].copy())
    finally:
        plt.close(fig)
    return frames


def render_frames(qpos_sequence, width: int = 320, height: int = 240):
    """(frames, how): MuJoCo's rendering when it works here, else the matplotlib drawing."""
    qpos_sequence = [np.asarray(q, np.float64) for q in qpos_sequence]
    try:
        return mujoco_frames(qpos_sequence, width, height), "mujoco"
    except Exception:  # no OpenGL context on this machine
        return draw_frames(qpos_sequence, width, height), "matplotlib"


def gif_bytes(frames, seconds_per_frame: float) -> bytes:
    """An animated GIF of the frames, looping."""
    from PIL import Image

    images = [Image.fromarray(np.asarray(f, np.uint8)) for f in frames]
    buffer = io.BytesIO()
    images[0].save(buffer, format="GIF", save_all=True, append_images=images[1:],
                   duration=int(round(1000 * seconds_per_frame)), loop=0)
    return buffer.getvalue()
