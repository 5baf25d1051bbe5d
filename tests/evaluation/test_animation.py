"""Watching: the template turned by the angles, stills written whole, videos embedded."""

import numpy as np
import pytest

from headpose_lib.core.errors import HeadposeError
from headpose_lib.core.rotation import euler_to_matrix
from headpose_lib.evaluation import animation
from headpose_lib.evaluation.scene import Partner
from headpose_lib.synthetic import face


def test_head_points_rotate_the_template():
    angles = np.array([[0.0, 0.0, 0.0], [10.0, -20.0, 5.0]])
    pts = animation.head_points(angles, "A")
    assert pts.shape == (2, 62, 3)
    np.testing.assert_allclose(pts[0], face.template("A"))
    np.testing.assert_allclose(pts[1], face.template("A") @ euler_to_matrix(angles[1]).T, atol=1e-9)
    d = animation.face_direction(np.array([[0.0, 30.0, 0.0]]))[0]  # yaw turns the face direction sideways
    assert abs(d[1, 0] - d[0, 0]) > 10


def test_still_is_a_png_that_shows_the_pose(tmp_path):
    rest, nod = np.zeros((60, 3)), np.tile([15.0, 0.0, 0.0], (60, 1))
    a = animation.still([Partner(rest, "rest", "A", True)], None, 0.5, tmp_path / "rest.png", size=(320, 240))
    b = animation.still([Partner(nod, "nod", "A", True)], None, 0.5, tmp_path / "nod.png", size=(320, 240), colours=64)
    from PIL import Image
    ia, ib = np.asarray(Image.open(a).convert("RGB"), float), np.asarray(Image.open(b).convert("RGB"), float)
    assert ia.shape == (240, 320, 3) and np.abs(ia - ib).mean() > 1.0  # a 15 degree nod changes the picture
    assert sorted(p.name for p in tmp_path.iterdir()) == ["nod.png", "rest.png"]
    with pytest.raises(HeadposeError, match="outside the clip"):
        animation.still([Partner(rest, "rest")], None, 5.0, tmp_path / "late.png")
    with pytest.raises(HeadposeError, match="png"):
        animation.still([Partner(rest, "rest")], None, 0.1, tmp_path / "still.jpg")


def test_video_html_embeds_the_file(tmp_path):
    p = tmp_path / "v.mp4"
    p.write_bytes(b"\x00\x00\x00\x18ftypmp42")
    html = animation.video_html(p)
    assert html.startswith("<video") and "data:video/mp4;base64,AAAAGGZ0eXBtcDQy" in html
