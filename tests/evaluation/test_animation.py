"""The watchable head: template landmarks turned by the angles, embedded and saved."""

import numpy as np

from headpose_lib.core.rotation import euler_to_matrix
from headpose_lib.evaluation import animation
from headpose_lib.synthetic import face


def test_head_points_rotate_the_template():
    angles = np.array([[0.0, 0.0, 0.0], [10.0, -20.0, 5.0]])
    pts = animation.head_points(angles, "A")
    assert pts.shape == (2, 62, 3)
    np.testing.assert_allclose(pts[0], face.template("A"))
    np.testing.assert_allclose(pts[1], face.template("A") @ euler_to_matrix(angles[1]).T, atol=1e-9)
    d = animation.face_direction(np.array([[0.0, 30.0, 0.0]]))[0]  # yaw turns the face direction sideways
    assert abs(d[1, 0] - d[0, 0]) > 10


def test_animation_embeds_and_saves(tmp_path):
    tracks = {"one": np.zeros((30, 3)), "two": np.tile([5.0, 10.0, 0.0], (30, 1))}
    anim = animation.animate(tracks, {"one": "A", "two": "B"}, fps_out=10, title="test")
    html = animation.to_html(anim)
    assert "<script" in html and "frames" in html.lower()
    path = animation.save_gif(anim, tmp_path / "head.gif", fps_out=10)
    assert path.read_bytes()[:4] == b"GIF8" and sorted(p.name for p in tmp_path.iterdir()) == ["head.gif"]
