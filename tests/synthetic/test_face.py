"""The face template: anatomy, groups, actors and the deformation modes."""

import numpy as np
import pytest

from headpose_lib.core.errors import HeadposeError
from headpose_lib.synthetic import face


def test_template_shape_and_position():
    t = face.template()
    assert t.shape == (62, 3) and np.isfinite(t).all()
    centre = t.mean(0)
    assert abs(centre[0]) < 1.0  # symmetric about the midline
    assert 50.0 <= centre[1] <= 80.0  # above the pivot
    assert 70.0 <= centre[2] <= 100.0  # in front of the pivot
    nose, chin = t[face.GROUPS["nose_tip"][0]], t[face.GROUPS["chin"][0]]
    forehead = t[face.GROUPS["forehead"][0]]
    assert nose[2] > t[face.GROUPS["eye_corners"], 2].max()  # the nose sticks out furthest
    assert forehead[1] > nose[1] > chin[1]


def test_groups_partition_all_points():
    every = np.concatenate(list(face.GROUPS.values()))
    assert np.array_equal(np.sort(every), np.arange(62))
    assert len(np.intersect1d(face.RIGID, face.NON_RIGID)) == 0
    assert len(face.RIGID) + len(face.NON_RIGID) == 62
    assert len(face.NAMES) == len(set(face.NAMES)) == 62


def test_actors_differ_and_are_deterministic():
    a, b = face.template("A"), face.template("B")
    assert np.array_equal(a, face.template("A"))
    size = lambda x: np.sqrt(((x - x.mean(0)) ** 2).sum(1).mean())
    assert size(a) < size(face.template()) < size(b)
    assert 0.85 < size(a) / size(b) < 0.95
    with pytest.raises(HeadposeError):
        face.template("C")


def test_deform_zero_is_zero_and_rigid_points_never_move():
    rng = np.random.default_rng(0)
    jaw, brow, blink = rng.uniform(0, 1, (3, 50))
    d = face.deform(jaw, brow, blink, "B")
    assert d.shape == (50, 62, 3)
    assert np.abs(d[:, face.RIGID]).max() == 0.0
    assert np.abs(face.deform(np.zeros(4), np.zeros(4), np.zeros(4))).max() == 0.0


def test_jaw_opens_down_and_back():
    d = face.deform(np.array([1.0]), np.zeros(1), np.zeros(1))[0]  # (62, 3)
    chin = d[face.GROUPS["chin"]]
    assert (chin[:, 1] < -10.0).all() and (chin[:, 2] < 0.0).all()
    moved = np.flatnonzero(np.abs(d).max(1) > 0)
    allowed = np.concatenate([face.GROUPS[g] for g in ("jaw", "chin", "outer_lips", "inner_lips")])
    assert np.isin(moved, allowed).all()
    jaw_line = face.GROUPS["jaw"]  # points near the hinge move least
    dist = np.linalg.norm(face.template()[jaw_line] - face.hinge(), axis=1)
    step = np.linalg.norm(d[jaw_line], axis=1)
    assert np.corrcoef(dist, step)[0, 1] > 0.9


def test_brow_raise_and_blink():
    one, zero = np.ones(1), np.zeros(1)
    brow = face.deform(zero, one, zero)[0]
    assert (brow[face.GROUPS["brows"], 1] > 4.0).all()
    assert np.isin(np.flatnonzero(np.abs(brow).max(1) > 0), face.GROUPS["brows"]).all()
    blink = face.deform(zero, zero, one)[0]
    lids = face.GROUPS["eyelids"]
    upper = [i for i in lids if "upper" in face.NAMES[i]]
    assert (blink[upper, 1] < -5.0).all()
    closed = face.template() + blink
    lower = [i for i in lids if "lower" in face.NAMES[i]]
    assert (closed[upper, 1] > closed[lower, 1]).all()  # the lids meet but do not cross
    with pytest.raises(HeadposeError):
        face.deform(np.zeros(3), np.zeros(2), np.zeros(3))
