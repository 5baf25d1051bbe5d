"""A closed head mesh from the 62-point face template: the face triangulated, closed behind by a simple skull.

The face is the Delaunay triangulation of the template's landmarks in front view (X, Y), so its vertices are
the landmarks themselves and move with them (the jaw opens, the head turns). The skull is a set of rings on an
ellipsoid (about 150 x 210 x 200 mm, as a head) that runs from the face's outline back to a pole behind the
head, so the mesh is closed. Coordinates are millimetres in the head frame of `synthetic/face.py` (origin at
the pivot on the neck, X to the subject's left, Y up, Z out of the face). Each triangle has a material
(skin, hair, eye, lip, mouth) for the shading of `scene.py`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import Delaunay

from headpose_lib.core.rotation import euler_to_matrix
from headpose_lib.synthetic import face

MATERIALS = ("skin", "hair", "eye", "lip", "mouth", "cloth")
SKULL_CENTRE_MM = np.array([0.0, 5.0, -90.0])  # relative to the nasion
SKULL_AXES_MM = np.array([74.0, 105.0, 100.0])  # semi-axes X, Y, Z
N_RINGS = 7  # skull rings between the face's outline and the back pole


@dataclass(frozen=True)
class HeadMesh:
    """Vertices (V, 3) mm in the head frame, triangles (F, 3) wound outwards, a material index per triangle."""

    vertices: np.ndarray   # (V, 3); the first 62 are the landmarks
    triangles: np.ndarray  # (F, 3) vertex indices
    material: np.ndarray   # (F,) index into MATERIALS
    centre: np.ndarray     # (3,) the skull's centre, inside the head


def _outline(xy: np.ndarray, tri: Delaunay) -> np.ndarray:
    """The convex outline of the front view as landmark indices, in angular order about the skull's centre."""
    hull = np.unique(tri.convex_hull)
    c = (face.PIVOT_TO_NASION_MM + SKULL_CENTRE_MM)[:2]
    ang = np.arctan2((xy[hull, 1] - c[1]) / SKULL_AXES_MM[1], (xy[hull, 0] - c[0]) / SKULL_AXES_MM[0])
    return hull[np.argsort(ang)]


def _materials(triangles: np.ndarray, n_face: int) -> np.ndarray:
    """Material per triangle: eyes, lips and the mouth from the landmark groups, hair on the upper back skull."""
    g = {name: set(face.GROUPS[name].tolist()) for name in face.GROUPS}
    eye = g["eye_corners"] | g["eyelids"]
    lips, inner = g["outer_lips"] | g["inner_lips"], g["inner_lips"]
    out = np.zeros(len(triangles), dtype=np.int64)
    for k, t in enumerate(triangles[:n_face].tolist()):
        s = set(t)
        if s <= inner:
            out[k] = MATERIALS.index("mouth")
        elif s <= lips:
            out[k] = MATERIALS.index("lip")
        elif s <= eye and len({face.NAMES[i][-2:] for i in s}) == 1:  # all on one side of the face
            out[k] = MATERIALS.index("eye")
    return out


def build(actor: str | None = None) -> HeadMesh:
    """The closed head mesh of an actor's face (None: the base template), at rest."""
    lm = face.template(actor)  # (62, 3)
    base = face.template(None)
    scale = np.ptp(lm, axis=0) / np.ptp(base, axis=0)  # (3,) the actor's proportions
    tri = Delaunay(base[:, :2])
    outline = _outline(base[:, :2], tri)  # (B,)
    centre = face.PIVOT_TO_NASION_MM + SKULL_CENTRE_MM
    # Each outline point starts a meridian of the ellipsoid: angle theta about the front-back axis, and phi
    # from the front pole, running from the point's own phi back to the pole behind the head.
    r = (base[outline] - centre) / SKULL_AXES_MM  # (B, 3)
    theta = np.arctan2(r[:, 1], r[:, 0])
    phi0 = np.arctan2(np.hypot(r[:, 0], r[:, 1]), r[:, 2])
    k = np.arange(1, N_RINGS + 1)[:, None] / (N_RINGS + 1)  # (R, 1)
    phi = phi0 + (np.pi - phi0) * k  # (R, B)
    unit = np.stack([np.sin(phi) * np.cos(theta), np.sin(phi) * np.sin(theta), np.cos(phi)], -1)  # (R, B, 3)
    rings = (centre + unit * SKULL_AXES_MM) * scale  # (R, B, 3)
    back = (centre - np.array([0.0, 0.0, SKULL_AXES_MM[2]])) * scale  # the pole behind the head
    vertices = np.concatenate([lm, rings.reshape(-1, 3), back[None]])  # (62 + R B + 1, 3)

    n_b, n_lm = len(outline), len(lm)
    ring_idx = np.concatenate([outline[None], n_lm + np.arange(N_RINGS * n_b).reshape(N_RINGS, n_b)])  # (R + 1, B)
    strips = []
    for a, b in zip(ring_idx[:-1], ring_idx[1:]):  # quads between neighbouring rings, two triangles each
        a1, b1 = np.roll(a, -1), np.roll(b, -1)
        strips += [np.stack([a, a1, b1], 1), np.stack([a, b1, b], 1)]
    cap = np.stack([ring_idx[-1], np.roll(ring_idx[-1], -1), np.full(n_b, len(vertices) - 1)], 1)
    triangles = np.concatenate([tri.simplices, *strips, cap])  # (F, 3)

    # Wind every triangle outwards: its normal points away from the centre of the head.
    v = vertices[triangles]  # (F, 3, 3)
    n = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    inward = np.einsum("fi,fi->f", n, v.mean(1) - centre * scale) < 0
    triangles[inward] = triangles[inward][:, ::-1]

    material = _materials(triangles, len(tri.simplices))
    skull = np.arange(len(tri.simplices), len(triangles))
    rel = vertices[triangles[skull]].mean(1) / scale - face.PIVOT_TO_NASION_MM  # (S, 3) nasion-relative, base size
    hair = (rel[:, 1] > 18.0) | ((rel[:, 1] > -25.0) & (rel[:, 2] < -95.0))  # top and upper back of the skull
    material[skull[hair]] = MATERIALS.index("hair")
    return HeadMesh(vertices, triangles, material, centre * scale)


def posed(mesh: HeadMesh, angles_deg: np.ndarray, landmarks: np.ndarray | None = None) -> np.ndarray:
    """The mesh's vertices (T, V, 3) turned by rotations (T, 3) degrees; `landmarks` (T, 62, 3) replace the face's."""
    a = np.asarray(angles_deg, np.float64).reshape(-1, 3)
    v = np.broadcast_to(mesh.vertices, (len(a), *mesh.vertices.shape)).copy()  # (T, V, 3)
    if landmarks is not None:
        v[:, :face.N_LANDMARKS] = landmarks
    return np.einsum("tij,tvj->tvi", euler_to_matrix(a), v)  # (T, V, 3)
