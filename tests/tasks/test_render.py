"""Pictures of the cart-pole: the matplotlib drawing puts the pole where qpos says, and
the animation is a real GIF."""
import math

import numpy as np

from tasks import render


def _darkest_column(frame, rows):
    """The mean x (pixel column) of the dark pixels in a band of rows: the pole."""
    band = frame[rows].astype(float).sum(axis=2)
    columns = np.nonzero(band < 500)[1]
    assert columns.size, "no pole in this band"
    return float(columns.mean())


def test_drawing_follows_the_cart_and_the_pole():
    upright, tilted_right = render.draw_frames([(0.0, 0.0), (0.0, 0.6)], width=320, height=240)
    assert upright.shape == (240, 320, 3) and upright.dtype == np.uint8
    top = slice(70, 100)  # rows between the cart and the tip of an upright pole
    centre = _darkest_column(upright, top)
    assert abs(centre - 160) < 12
    # A positive hinge angle turns the pole towards +x (MuJoCo's hinge about +y).
    assert _darkest_column(tilted_right, top) > centre + 8
    moved = render.draw_frames([(1.0, math.pi)], width=320, height=240)[0]
    assert not np.array_equal(moved, upright)


def test_render_frames_reports_how_and_gif_round_trips():
    frames, how = render.render_frames([(0.0, math.pi), (0.3, 2.0)], width=160, height=120)
    assert how in ("mujoco", "matplotlib")
    assert len(frames) == 2 and frames[0].shape == (120, 160, 3)
    data = render.gif_bytes(frames, seconds_per_frame=0.04)
    assert data[:6] == b"GIF89a"
    from io import BytesIO

    from PIL import Image

    assert Image.open(BytesIO(data)).n_frames == 2
