"""A 62-point 3D face landmark template, its anatomical groups, and its non-rigid deformation modes.

Coordinates are millimetres in the head frame of `headpose_lib.core.rotation` (X to the subject's left, Y up,
Z out of the face), with the origin at the head's rotation pivot near the top of the neck: the face sits
about 90 mm in front of it and about 60 mm above it, so rotating the template about the origin moves the
face the way a head turns on the neck. Zero pose is the face looking straight along +Z.

The groups say which points are anatomically rigid (skull-fixed: forehead, nose, eye corners, upper
cheeks) and which deform (jaw, chin, lips, brows, eyelids). They are ground truth for tests and plots only:
`headpose_lib.corpus.procrustes` chooses its stable points from the data, as a real corpus has unlabelled points.
"""

from __future__ import annotations

import numpy as np

from headpose_lib.core.errors import HeadposeError

N_LANDMARKS = 62
JAW_MAX_DEG = 15.0   # jaw = 1 opens the mandible 15 degrees about its hinge
BROW_MAX_MM = 8.0    # brow = 1 raises the brows 8 mm
PIVOT_TO_NASION_MM = np.array([0.0, 85.0, 92.0])  # nasion (bridge of the nose) relative to the pivot
HINGE_FROM_NASION_MM = np.array([0.0, -28.0, -80.0])  # jaw hinge (condyles, in front of the ears)
ACTORS = {"A": "female", "B": "male"}

# One side of the face (+X, the subject's left) or the midline, in a nasion-centred frame (mm).
# Each entry: group, name, (x, y, z); points with x > 0 are mirrored to -x, right side first.
_HALF_FACE = [
    ("forehead", "forehead_mid", (0.0, 40.0, 0.0)),
    ("forehead", "forehead_inner", (20.0, 38.0, -5.0)),
    ("forehead", "forehead_outer", (42.0, 32.0, -20.0)),
    ("brows", "brow_1", (15.0, 12.0, -2.0)),
    ("brows", "brow_2", (25.0, 15.0, -4.0)),
    ("brows", "brow_3", (35.0, 16.0, -8.0)),
    ("brows", "brow_4", (45.0, 14.0, -14.0)),
    ("brows", "brow_5", (53.0, 9.0, -22.0)),
    ("eye_corners", "eye_inner", (16.0, -2.0, -10.0)),
    ("eye_corners", "eye_outer", (46.0, 0.0, -24.0)),
    ("eyelids", "lid_upper_inner", (25.0, 5.0, -8.0)),
    ("eyelids", "lid_upper_outer", (36.0, 5.0, -12.0)),
    ("eyelids", "lid_lower_inner", (25.0, -6.0, -9.0)),
    ("eyelids", "lid_lower_outer", (36.0, -5.0, -13.0)),
    ("nose_bridge", "nasion", (0.0, 0.0, 0.0)),
    ("nose_bridge", "bridge_mid", (0.0, -13.0, 6.0)),
    ("nose_bridge", "bridge_low", (0.0, -26.0, 13.0)),
    ("nose_tip", "nose_tip", (0.0, -40.0, 22.0)),
    ("nostrils", "nostril", (15.0, -42.0, 6.0)),
    ("cheeks", "cheek_outer", (48.0, -20.0, -20.0)),
    ("cheeks", "cheek_inner", (34.0, -27.0, -6.0)),
    ("jaw", "jaw_1", (66.0, -34.0, -55.0)),
    ("jaw", "jaw_2", (62.0, -54.0, -40.0)),
    ("jaw", "jaw_3", (50.0, -72.0, -22.0)),
    ("jaw", "jaw_4", (28.0, -88.0, -8.0)),
    ("chin", "chin_mid", (0.0, -86.0, 5.0)),
    ("chin", "chin_side", (14.0, -84.0, 1.0)),
    ("outer_lips", "mouth_corner", (25.0, -62.0, -4.0)),
    ("outer_lips", "lip_upper_mid", (0.0, -54.0, 10.0)),
    ("outer_lips", "lip_upper_side", (11.0, -55.0, 8.0)),
    ("outer_lips", "lip_lower_mid", (0.0, -70.0, 8.0)),
    ("outer_lips", "lip_lower_side", (11.0, -69.0, 6.0)),
    ("inner_lips", "inner_upper_mid", (0.0, -60.0, 6.0)),
    ("inner_lips", "inner_upper_side", (9.0, -60.0, 5.0)),
    ("inner_lips", "inner_lower_mid", (0.0, -64.0, 6.0)),
    ("inner_lips", "inner_lower_side", (9.0, -63.0, 5.0)),
]

RIGID_GROUPS = ("forehead", "eye_corners", "nose_bridge", "nose_tip", "nostrils", "cheeks")
NON_RIGID_GROUPS = ("brows", "eyelids", "jaw", "chin", "outer_lips", "inner_lips")


def _build() -> tuple[list[str], np.ndarray, dict[str, np.ndarray]]:
    """Expand the half face into 62 named points grouped in the order of `_HALF_FACE`."""
    names, coords, groups = [], [], {}
    for group, name, (x, y, z) in _HALF_FACE:
        sides = [("", x)] if x == 0.0 else [("_r", -x), ("_l", x)]
        for suffix, sx in sides:
            groups.setdefault(group, []).append(len(names))
            names.append(name + suffix)
            coords.append((sx, y, z))
    pts = np.asarray(coords) + PIVOT_TO_NASION_MM  # (62, 3)
    return names, pts, {g: np.asarray(i) for g, i in groups.items()}


NAMES, _BASE, GROUPS = _build()
RIGID = np.sort(np.concatenate([GROUPS[g] for g in RIGID_GROUPS]))
NON_RIGID = np.sort(np.concatenate([GROUPS[g] for g in NON_RIGID_GROUPS]))
assert len(NAMES) == N_LANDMARKS and len(RIGID) + len(NON_RIGID) == N_LANDMARKS

# Per-actor proportions: overall scale, extra width (X) scale, seed of the small individual asymmetries.
_ACTOR_SHAPE = {"A": (0.93, 0.97, 1001), "B": (1.06, 1.03, 2002)}
_ASYMMETRY_MM = 1.0


def _actor_scale(actor: str | None) -> np.ndarray:
    """Per-axis scale (3,) of an actor's face relative to the base template."""
    if actor is None:
        return np.ones(3)
    if actor not in _ACTOR_SHAPE:
        raise HeadposeError(None, f"unknown actor {actor!r}: expected one of {sorted(_ACTOR_SHAPE)}")
    scale, width, _ = _ACTOR_SHAPE[actor]
    return scale * np.array([width, 1.0, 1.0])


def template(actor: str | None = None) -> np.ndarray:
    """The neutral face (62, 3) in mm, head-centred; `actor` "A" (female, smaller) or "B" (male, larger)."""
    s = _actor_scale(actor)
    if actor is None:
        return _BASE.copy()
    jitter = np.random.default_rng(_ACTOR_SHAPE[actor][2]).normal(0.0, _ASYMMETRY_MM, _BASE.shape)  # (62, 3)
    return _BASE * s + jitter


def hinge(actor: str | None = None) -> np.ndarray:
    """The jaw hinge point (3,) in mm, head-centred; the jaw opens about the X axis through it."""
    return (PIVOT_TO_NASION_MM + HINGE_FROM_NASION_MM) * _actor_scale(actor)


# Jaw weights: 1 = carried rigidly by the mandible, fractions for the mouth corners that stretch.
_JAW_WEIGHT = np.zeros(N_LANDMARKS)
_JAW_WEIGHT[GROUPS["jaw"]] = 1.0
_JAW_WEIGHT[GROUPS["chin"]] = 1.0
for _n in ("lip_lower_mid", "lip_lower_side_r", "lip_lower_side_l",
           "inner_lower_mid", "inner_lower_side_r", "inner_lower_side_l"):
    _JAW_WEIGHT[NAMES.index(_n)] = 1.0
for _n in ("mouth_corner_r", "mouth_corner_l"):
    _JAW_WEIGHT[NAMES.index(_n)] = 0.5
_JAW_POINTS = np.flatnonzero(_JAW_WEIGHT)
# The upper lip is not on the mandible but rises and pushes forward a little as the mouth opens (mm at jaw = 1).
_UPPER_LIP_LIFT = {"lip_upper_mid": 2.5, "lip_upper_side_r": 2.0, "lip_upper_side_l": 2.0,
                   "inner_upper_mid": 3.5, "inner_upper_side_r": 3.0, "inner_upper_side_l": 3.0}
_UPPER_LIP_POINTS = np.array([NAMES.index(n) for n in _UPPER_LIP_LIFT])
_UPPER_LIP_MM = np.array(list(_UPPER_LIP_LIFT.values()))
_UPPER_LIP_FORWARD = 0.5  # mm forward per mm raised

# Brow raise: inner and middle brow rise most, the tail less, with a little forward motion.
_BROW_PROFILE = {"brow_1": 0.85, "brow_2": 1.0, "brow_3": 1.0, "brow_4": 0.85, "brow_5": 0.65}
_BROW_POINTS = np.array([NAMES.index(n + s) for n in _BROW_PROFILE for s in ("_r", "_l")])
_BROW_WEIGHT = np.array([_BROW_PROFILE[NAMES[i][:-2]] for i in _BROW_POINTS])
_BROW_FORWARD = 0.15  # mm forward per mm raised

# Blink: upper lids travel down to the lower lids and a little forward over the cornea.
_UPPER_LIDS = np.array([NAMES.index(n) for n in
                        ("lid_upper_inner_r", "lid_upper_inner_l", "lid_upper_outer_r", "lid_upper_outer_l")])
_LOWER_LIDS = np.array([NAMES.index(n) for n in
                        ("lid_lower_inner_r", "lid_lower_inner_l", "lid_lower_outer_r", "lid_lower_outer_l")])
_LID_FORWARD_MM = 2.0
_LOWER_LID_RISE_MM = 0.5


def deform(jaw: np.ndarray, brow: np.ndarray, blink: np.ndarray, actor: str | None = None) -> np.ndarray:
    """Displacements (T, 62, 3) in mm of jaw opening, brow raise and blink, each (T,) nominally in [0, 1]."""
    jaw, brow, blink = (np.asarray(v, dtype=np.float64).reshape(-1) for v in (jaw, brow, blink))
    if not len(jaw) == len(brow) == len(blink):
        raise HeadposeError(None, f"deform: jaw, brow, blink lengths differ ({len(jaw)}, {len(brow)}, {len(blink)})")
    shape, s = template(actor), _actor_scale(actor)
    out = np.zeros((len(jaw), N_LANDMARKS, 3))  # (T, 62, 3)

    # Jaw: rotate the mandible points about the hinge's X axis; positive angle moves the chin down and back.
    a = np.deg2rad(JAW_MAX_DEG) * jaw[:, None]  # (T, 1)
    rel = shape[_JAW_POINTS] - hinge(actor)  # (J, 3)
    c1, sn = np.cos(a) - 1.0, np.sin(a)  # (T, 1)
    w = _JAW_WEIGHT[_JAW_POINTS]  # (J,)
    out[:, _JAW_POINTS, 1] = w * (c1 * rel[:, 1] - sn * rel[:, 2])  # (T, J)
    out[:, _JAW_POINTS, 2] = w * (sn * rel[:, 1] + c1 * rel[:, 2])  # (T, J)

    lift = jaw[:, None] * _UPPER_LIP_MM * s[1]  # (T, 6)
    out[:, _UPPER_LIP_POINTS, 1] += lift
    out[:, _UPPER_LIP_POINTS, 2] += _UPPER_LIP_FORWARD * lift

    # Brows: straight up, with a little forward motion.
    lift = BROW_MAX_MM * s[1] * brow[:, None] * _BROW_WEIGHT  # (T, 10)
    out[:, _BROW_POINTS, 1] += lift
    out[:, _BROW_POINTS, 2] += _BROW_FORWARD * lift

    # Blink: upper lids close the gap to the lower lids (less 1 mm), the lower lids rise 0.5 mm.
    gap = shape[_UPPER_LIDS, 1] - shape[_LOWER_LIDS, 1] - 1.0  # (4,)
    out[:, _UPPER_LIDS, 1] -= blink[:, None] * gap
    out[:, _UPPER_LIDS, 2] += blink[:, None] * _LID_FORWARD_MM * s[2]
    out[:, _LOWER_LIDS, 1] += blink[:, None] * _LOWER_LID_RISE_MM * s[1]
    return out
