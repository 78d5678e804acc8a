"""The model viewer's pages: the camera is aimed so the model fills the frame."""

from __future__ import annotations

import numpy as np
import pytest
from screenshots import changed_pixels, filled_height_fraction, screenshot

from drake_manifold.errors import InputError
from drake_manifold.visualization.meshcat import (
    aim_camera_at_box,
    page_meshcat,
    srcdoc_iframe,
    view_model,
)


class _Camera:
    """Records SetCameraPose calls (a Meshcat stand-in)."""

    def SetCameraPose(self, camera, target):  # Meshcat's name
        self.camera, self.target = np.asarray(camera), np.asarray(target)


def test_front_view_distance_fits_the_box_in_the_field_of_view():
    camera = _Camera()
    position = aim_camera_at_box(camera, [0, 0, 0], [0.1, 0.2, 0.34], view="front", fill=0.5)
    np.testing.assert_allclose(camera.target, [0.05, 0.1, 0.17])
    radius = 0.5 * np.linalg.norm([0.1, 0.2, 0.34])
    distance = np.linalg.norm(position - camera.target)
    # The bounding sphere spans half of the vertical field of view (75 degrees).
    assert 2 * radius / (2 * distance * np.tan(np.radians(37.5))) == pytest.approx(0.5)
    assert position[2] > camera.target[2]  # from above


def test_top_view_looks_down_with_y_up_the_screen():
    camera = _Camera()
    position = aim_camera_at_box(camera, [-1, 0, 0], [1, 2, 0.1], view="top", fill=0.5)
    direction = (camera.target - position) / np.linalg.norm(camera.target - position)
    assert direction[2] < -0.999 and direction[1] > 0  # straight down, a hair towards +y
    with pytest.raises(InputError, match="view"):
        aim_camera_at_box(camera, [0, 0, 0], [1, 1, 1], view="side")
    with pytest.raises(InputError, match="lower <= upper"):
        aim_camera_at_box(camera, [0, 0, 0], [-1, 1, 1])


def test_srcdoc_iframe_escapes_the_page():
    frame = srcdoc_iframe('<html><p class="a">&</p></html>', height_px=300)
    assert frame.startswith('<iframe srcdoc="&lt;html&gt;&lt;p class=&quot;a&quot;&gt;&amp;')
    assert 'height="300"' in frame
    with pytest.raises(InputError):
        srcdoc_iframe("<html></html>", height_px=0)


@pytest.mark.parametrize("name", ["khr1hv", "three_link_arm"])
def test_view_page_shows_the_model_filling_the_frame(name, tmp_path):
    """Screenshots of the page and of the same scene with the model hidden: the model's
    pixels span at least a third of the frame's height (the views ``drake-manifold view``
    shows: the wings' own, registered as the command registers them)."""
    from drake_manifold.cli.view import register_shipped_views

    register_shipped_views()
    meshcat = page_meshcat()
    page = view_model(name, html=tmp_path / "page.html", meshcat=meshcat)
    meshcat.SetProperty(f"/drake/visualizer/{name}", "visible", False)
    hidden = tmp_path / "hidden.html"
    hidden.write_text(meshcat.StaticHtml())
    screenshot(page, tmp_path / "page.png", tmp_path)
    screenshot(hidden, tmp_path / "hidden.png", tmp_path)
    model = changed_pixels(tmp_path / "page.png", tmp_path / "hidden.png")
    # Measured: the KHR-1HV spans about 55 % of the height, the arm about 70 %.
    assert filled_height_fraction(model) >= 1 / 3
    assert model.mean() > 0.01  # a solid model, not a few stray pixels
