"""The head mesh: closed, wound outwards, its face made of the template's landmarks."""

from collections import Counter

import numpy as np
import pytest

from headpose_lib.core.rotation import euler_to_matrix
from headpose_lib.evaluation import mesh
from headpose_lib.synthetic import face


@pytest.mark.parametrize("actor", [None, "A", "B"])
def test_mesh_is_closed_and_wound_outwards(actor):
    m = mesh.build(actor)
    edges = Counter(tuple(sorted((t[i], t[(i + 1) % 3]))) for t in m.triangles.tolist() for i in range(3))
    assert set(edges.values()) == {2}  # every edge is shared by exactly two triangles: no holes
    v = m.vertices[m.triangles]  # (F, 3, 3)
    volume = np.einsum("fi,fi->f", v[:, 0], np.cross(v[:, 1], v[:, 2])).sum() / 6 / 1e6  # litres
    assert 1.5 < volume < 6.0  # positive: the normals point out; about a head's size
    np.testing.assert_allclose(m.vertices[:face.N_LANDMARKS], face.template(actor))
    for name in ("skin", "hair", "eye", "lip", "mouth"):
        assert (m.material == mesh.MATERIALS.index(name)).any(), name


def test_posed_turns_the_mesh_and_takes_moved_landmarks():
    m = mesh.build("B")
    angles = np.array([[0.0, 0.0, 0.0], [5.0, 8.0, 3.0]])
    v = mesh.posed(m, angles)
    np.testing.assert_allclose(v[0], m.vertices)
    np.testing.assert_allclose(v[1], m.vertices @ euler_to_matrix(angles[1]).T, atol=1e-9)
    opened = face.template("B") + face.deform(np.ones(1), np.zeros(1), np.zeros(1), "B")[0]
    w = mesh.posed(m, angles[:1], opened[None])[0]
    assert np.allclose(w[face.N_LANDMARKS:], m.vertices[face.N_LANDMARKS:])  # the skull stays
    chin = face.NAMES.index("chin_mid")
    assert w[chin, 1] < m.vertices[chin, 1] - 5  # the jaw opened
