"""Tests of mjxwalk.env.geometry: PNPoly, convex hull, the feet's support polygon and the CoP."""

from __future__ import annotations

import itertools
from fractions import Fraction

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from matplotlib.path import Path

from mjxwalk import atlas
from mjxwalk.env import geometry

# Compiled once per session; the unbatched eager calls are compared against these below.
pnpoly_points = jax.jit(jax.vmap(geometry.pnpoly, in_axes=(0, None, None)))
hull_jit = jax.jit(geometry.convex_hull)
hull_batch = jax.jit(jax.vmap(geometry.convex_hull))
support_jit = jax.jit(geometry.support_polygon)

# Hand-derived footprint numbers (see atlas.FOOT_CORNERS): heel and sole-front x, toe-tip x,
# sole and toe half widths.
HEEL, FRONT, TOE = -0.0905, 0.1365, 0.1725
HALF_W, TOE_W = 0.0669435, 0.04
SOLE_BOTTOM = 0.074119  # depth of the sole's bottom face below the foot body origin
FEET_Y = 0.11


def _hull(points, valid=None):
    points = np.asarray(points, np.float32)
    valid = np.ones(len(points), bool) if valid is None else np.asarray(valid)
    vertices, mask = hull_jit(points, valid)
    vertices, mask = np.asarray(vertices), np.asarray(mask)
    # Packed: the mask is a prefix, and the padding rows are zero.
    h = int(mask.sum())
    assert mask[:h].all()
    np.testing.assert_array_equal(vertices[h:], 0.0)
    return vertices[:h]


def _monotone_chain(points):
    """Andrew's monotone chain on exact coordinates (plain Python): strict hull, CCW, lowest first.

    Collinear points are dropped (``<= 0`` pops them), duplicates collapse through ``set``.
    """
    pts = sorted(set(points))
    if len(pts) <= 2:
        return pts

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    def half(seq):
        out = []
        for p in seq:
            while len(out) >= 2 and cross(out[-2], out[-1], p) <= 0:
                out.pop()
            out.append(p)
        return out

    lower, upper = half(pts), half(reversed(pts))
    hull = lower[:-1] + upper[:-1]
    # All collinear: the chain leaves the two end points.
    return hull


def _rot_x(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _flat_feet(z_left=SOLE_BOTTOM, z_right=SOLE_BOTTOM):
    pos = np.array([[0.0, FEET_Y, z_left], [0.0, -FEET_Y, z_right]])
    rot = np.stack([np.eye(3), np.eye(3)])
    return pos, rot


# --- PNPoly -------------------------------------------------------------------------------------


def _segment_distance(points, a, b):
    ab = b - a
    t = np.clip(((points - a) @ ab) / (ab @ ab), 0.0, 1.0)
    return np.linalg.norm(points - (a + t[:, None] * ab), axis=1)


def _random_polygon(rng, n, convex):
    """n vertices sorted by angle around a centre: a convex one on an ellipse, else a star."""
    angles = np.sort(rng.uniform(0.0, 2.0 * np.pi, n))
    centre = rng.uniform(-0.3, 0.3, 2)
    if convex:
        radii = np.stack([np.cos(angles) * rng.uniform(0.4, 0.8), np.sin(angles) * 0.6], 1)
    else:
        r = rng.uniform(0.15, 0.8, n)
        radii = np.stack([np.cos(angles) * r, np.sin(angles) * r], 1)
    vertices = centre + radii
    return vertices[::-1] if rng.random() < 0.5 else vertices  # both orientations


@pytest.mark.parametrize("convex", [True, False])
def test_pnpoly_matches_matplotlib(convex):
    rng = np.random.default_rng(0 if convex else 1)
    rows = 16
    checked = 0
    for _ in range(12):
        n = int(rng.integers(3, rows + 1))
        poly = _random_polygon(rng, n, convex).astype(np.float32)
        # Padding rows hold junk on purpose: the mask alone must keep them out.
        vertices = np.concatenate([poly, rng.uniform(-5, 5, (rows - n, 2)).astype(np.float32)])
        mask = np.arange(rows) < n
        # Points over the polygon's bounding box and a margin around it, so both answers occur
        # even for a thin polygon.
        lo, hi = poly.min(0) - 0.1, poly.max(0) + 0.1
        points = rng.uniform(lo, hi, (3000, 2)).astype(np.float32)
        p64, v64 = points.astype(np.float64), poly.astype(np.float64)
        near = np.zeros(len(points), bool)
        for i in range(n):
            near |= _segment_distance(p64, v64[i], v64[(i + 1) % n]) < 1e-6
        expected = Path(v64, closed=False).contains_points(p64)
        got = np.asarray(pnpoly_points(jnp.asarray(points), vertices, mask))
        np.testing.assert_array_equal(got[~near], expected[~near])
        assert 0 < expected.sum() < len(points)
        checked += (~near).sum()
    assert checked > 30000


def test_pnpoly_hand_cases():
    square = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [9, 9], [9, -9]], np.float32)
    mask = np.array([True] * 4 + [False] * 2)
    inside = geometry.pnpoly(jnp.array([0.5, 0.5]), square, mask)
    outside = geometry.pnpoly(jnp.array([1.5, 0.5]), square, mask)
    assert bool(inside) and not bool(outside)
    # Point (5, 0.2) is inside the polygon the padding would make if it were not skipped.
    assert not bool(geometry.pnpoly(jnp.array([5.0, 0.2]), square, mask))
    # A concave L: (1.5, 1.5) is in the notch.
    ell = np.array([[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2]], np.float32)
    full = np.ones(6, bool)
    assert not bool(geometry.pnpoly(jnp.array([1.5, 1.5]), ell, full))
    assert bool(geometry.pnpoly(jnp.array([0.5, 1.5]), ell, full))
    assert bool(geometry.pnpoly(jnp.array([1.5, 0.5]), ell, full))
    # Fewer than 3 valid vertices: never inside, even a point "between" them.
    two = np.array([True, True, False, False, False, False])
    assert not bool(geometry.pnpoly(jnp.array([0.5, 0.0]), square, two))
    assert not bool(geometry.pnpoly(jnp.array([0.5, 0.5]), square, np.zeros(6, bool)))


def test_pnpoly_scattered_mask_equals_packed():
    # Edges run between consecutive valid vertices even when padding sits between them.
    rng = np.random.default_rng(2)
    poly = _random_polygon(rng, 7, convex=False).astype(np.float32)
    scattered = np.zeros((12, 2), np.float32) + 7.0
    slots = np.array([0, 2, 3, 6, 8, 9, 11])
    scattered[slots] = poly
    smask = np.zeros(12, bool)
    smask[slots] = True
    points = jnp.asarray(rng.uniform(-1, 1, (2000, 2)).astype(np.float32))
    packed = pnpoly_points(points, poly, np.ones(7, bool))
    np.testing.assert_array_equal(pnpoly_points(points, scattered, smask), packed)


# --- convex hull --------------------------------------------------------------------------------


def test_hull_square_with_interior_collinear_and_duplicates():
    # Corners listed out of order; interior points; an edge midpoint (1, 0) and another on the
    # left edge (0, 1); a duplicated corner; a masked-out point far outside.
    points = [
        [2, 2], [1, 1], [0, 2], [1, 0], [0.5, 1.5], [2, 0], [0, 0], [0, 1], [2, 2], [1.5, 0.3],
        [9, 9], [1.2, 1.7],
    ]  # fmt: skip
    valid = np.ones(12, bool)
    valid[10] = False
    np.testing.assert_array_equal(_hull(points, valid), [[0, 0], [2, 0], [2, 2], [0, 2]])


def test_hull_triangle_two_points_one_and_none():
    triangle = [[1, 3], [0, 0], [4, 1], [1.5, 1.5], [2, 0.5]]
    np.testing.assert_array_equal(_hull(triangle), [[0, 0], [4, 1], [1, 3]])
    # Two distinct points (one duplicated) and padding: a segment, lowest-x first.
    two = [[3, 1], [1, 2], [3, 1], [0, 0]]
    np.testing.assert_array_equal(_hull(two, [True, True, True, False]), [[1, 2], [3, 1]])
    # Collinear only: the two end points.
    line = [[1, 1], [3, 3], [0, 0], [2, 2]]
    np.testing.assert_array_equal(_hull(line), [[0, 0], [3, 3]])
    np.testing.assert_array_equal(_hull([[5, 5], [5, 5], [1, 1]], [True, True, False]), [[5, 5]])
    assert _hull([[5, 5], [1, 1]], [False, False]).shape == (0, 2)


def test_hull_lowest_x_tie_starts_at_lowest_y():
    # Three points share the lowest x; the hull starts at the lowest of them, goes CCW.
    points = [[0, 1], [1, 0.5], [0, -1], [0, 0]]
    np.testing.assert_array_equal(_hull(points), [[0, -1], [1, 0.5], [0, 1]])


def test_hull_matches_monotone_chain_on_grids():
    # Small integer grids give many duplicates and collinear triples, exact in float32.
    rng = np.random.default_rng(3)
    sets = rng.integers(0, 5, (300, 12, 2)).astype(np.float32)
    valid = rng.random((300, 12)) < 0.8
    vertices, mask = map(np.asarray, hull_batch(sets, valid))
    for pts, ok, verts, m in zip(sets, valid, vertices, mask, strict=True):
        expected = _monotone_chain([tuple(int(c) for c in p) for p in pts[ok]])
        np.testing.assert_array_equal(verts[m], np.array(expected, np.float32).reshape(-1, 2))


def _area(vertices):
    x, y = np.asarray(vertices, np.float64).T
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def _near_hull_edge(points, hull, dist):
    """Whether a point that is not a vertex of ``hull`` lies within ``dist`` of one of its edges."""
    others = np.array([p for p in points if not any((p == hull).all(1))], np.float64)
    if len(hull) < 2 or len(others) == 0:
        return False
    edges = zip(hull, np.roll(hull, -1, axis=0), strict=True)
    return any((_segment_distance(others, a, b) < dist).any() for a, b in edges)


def test_hull_matches_monotone_chain_on_random_points():
    rng = np.random.default_rng(4)
    sets = rng.normal(size=(200, 12, 2)).astype(np.float32)
    valid = rng.random((200, 12)) < 0.9
    vertices, mask = map(np.asarray, hull_batch(sets, valid))
    compared = 0
    for pts, ok, verts, m in zip(sets, valid, vertices, mask, strict=True):
        # Exact rational arithmetic on the float32 values: an independent, rounding-free reference.
        expected = _monotone_chain([(Fraction(float(x)), Fraction(float(y))) for x, y in pts[ok]])
        expected = np.array([[float(x), float(y)] for x, y in expected], np.float32)
        # A point within the hull's tolerance of an edge may go either way (the grid test covers
        # exact collinearity); such near-degenerate sets are left out.
        if _near_hull_edge(pts[ok].astype(np.float64), expected.astype(np.float64), 1e-4):
            continue
        compared += 1
        np.testing.assert_array_equal(verts[m], expected)
        if len(expected) >= 3:
            assert _area(verts[m]) > 0  # counter-clockwise
            np.testing.assert_allclose(_area(verts[m]), _area(expected), rtol=1e-6)
    assert compared > 150


def test_hull_brute_force_vertex_property():
    # Independent check: a valid point is a vertex iff it is not in the closed hull of the others.
    rng = np.random.default_rng(5)
    for _ in range(40):
        pts = rng.uniform(-1, 1, (12, 2)).astype(np.float32)
        verts = {tuple(v) for v in _hull(pts)}
        for i, p in enumerate(pts):
            others = [tuple(map(Fraction, map(float, q))) for j, q in enumerate(pts) if j != i]
            hull = _monotone_chain(others)
            pf = tuple(map(Fraction, map(float, p)))
            n = len(hull)
            covered = (
                all(
                    (b[0] - a[0]) * (pf[1] - a[1]) - (b[1] - a[1]) * (pf[0] - a[0]) >= 0
                    for a, b in zip(hull, hull[1:] + hull[:1], strict=True)
                )
                and n >= 3
            )
            assert (tuple(p) in verts) == (not covered)


# --- support polygon ----------------------------------------------------------------------------


def test_foot_corners_from_mjcf():
    # The sole box spans x 0.023 -+ 0.1135, its bottom at -0.049119 - 0.025; the toe box spans
    # x up to 0.1225 + 0.05 with half width 0.04, its bottom at -0.0641 - 0.01.
    expected = [
        [HEEL, -HALF_W, -SOLE_BOTTOM],
        [FRONT, -HALF_W, -SOLE_BOTTOM],
        [TOE, -TOE_W, -0.0741],
        [TOE, TOE_W, -0.0741],
        [FRONT, HALF_W, -SOLE_BOTTOM],
        [HEEL, HALF_W, -SOLE_BOTTOM],
    ]
    np.testing.assert_allclose(atlas.FOOT_CORNERS, expected, atol=1e-12)


def test_sole_corners_world_applies_pose():
    pos = np.array([[1.0, 2.0, 3.0], [-1.0, 0.0, 0.5]])
    rz = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # 90 deg about z
    rot = np.stack([rz, np.eye(3)])
    corners = np.asarray(geometry.sole_corners_world(pos, rot))
    assert corners.shape == (12, 3)
    # Left heel, right side (-0.0905, -0.0669435, -0.074119) rotated: (x, y) -> (-y, x).
    np.testing.assert_allclose(corners[0], [1.0669435, 1.9095, 3 - SOLE_BOTTOM], atol=1e-6)
    np.testing.assert_allclose(corners[6], [-1.0905, -HALF_W, 0.5 - SOLE_BOTTOM], atol=1e-6)


def test_support_polygon_both_feet_flat():
    corners = geometry.sole_corners_world(*_flat_feet())
    vertices, mask, contact = map(np.asarray, support_jit(corners, 0.003))
    assert contact.all()
    # The inner heels lie on the back edge and the inner toe tips on the front edge: not vertices.
    out = FEET_Y + HALF_W  # 0.1769435
    expected = [
        [HEEL, -out], [FRONT, -out], [TOE, -0.15], [TOE, 0.15], [FRONT, out], [HEEL, out],
    ]  # fmt: skip
    assert mask.sum() == 6 and mask[:6].all()
    np.testing.assert_allclose(vertices[:6], expected, atol=1e-6)
    np.testing.assert_array_equal(vertices[6:], 0.0)


def test_support_polygon_one_foot_lifted():
    corners = geometry.sole_corners_world(*_flat_feet(z_left=SOLE_BOTTOM + 0.05))
    vertices, mask, contact = map(np.asarray, support_jit(corners, 0.003))
    np.testing.assert_array_equal(contact, [False] * 6 + [True] * 6)
    # The right foot's own footprint, at y = -0.11.
    expected = [
        [HEEL, -0.1769435], [FRONT, -0.1769435], [TOE, -0.15], [TOE, -0.07],
        [FRONT, -0.0430565], [HEEL, -0.0430565],
    ]  # fmt: skip
    assert mask.sum() == 6
    np.testing.assert_allclose(vertices[:6], expected, atol=1e-6)


def test_support_polygon_foot_on_outer_edge():
    # The left foot rolled outwards by 0.3 rad about its x axis (the inner edge lifts), placed so
    # its outer long side (heel and sole-front corners at local y = +0.0669435) lies on the floor
    # at world y = 0.18. Its outer toe tip (local y = 0.04) is then 0.0269435 * sin(0.3) = 8 mm up.
    rot = _rot_x(-0.3)
    edge_local = atlas.FOOT_CORNERS[5]
    left_pos = np.array([0.0, 0.18, 0.0]) - rot @ np.array([0.0, *edge_local[1:]])
    pos = np.array([left_pos, [0.0, -FEET_Y, SOLE_BOTTOM]])
    corners = geometry.sole_corners_world(pos, np.stack([rot, np.eye(3)]))
    np.testing.assert_allclose(np.asarray(corners)[[4, 5], 2], 0.0, atol=1e-6)
    vertices, mask, contact = map(np.asarray, support_jit(corners, 0.003))
    np.testing.assert_array_equal(contact, [False, False, False, False, True, True] + [True] * 6)
    # Hull of the right footprint and the left edge: the right inner toe tip (0.1725, -0.07) lies
    # outside the line from (0.1725, -0.15) to (0.1365, 0.18), the right inner sole front
    # (0.1365, -0.043) inside the next one, and the right inner heel on the back edge x = -0.0905.
    expected = [
        [HEEL, -0.1769435], [FRONT, -0.1769435], [TOE, -0.15], [TOE, -0.07],
        [FRONT, 0.18], [HEEL, 0.18],
    ]  # fmt: skip
    assert mask.sum() == 6
    np.testing.assert_allclose(vertices[:6], expected, atol=1e-6)


def test_support_polygon_far_from_origin_and_yawed():
    # Both feet flat, the stance yawed by 0.7 rad and moved 40 m away: float32 rounds the corners
    # by a few micrometres, which must not break the march (the inner heels stay off the hull).
    yaw = 0.7
    c, s = np.cos(yaw), np.sin(yaw)
    rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    shift = np.array([40.0, -25.0, 0.0])
    pos, _ = _flat_feet()
    pos = (pos @ rz.T + shift).astype(np.float32)
    corners = geometry.sole_corners_world(pos, np.stack([rz, rz]).astype(np.float32))
    vertices, mask, contact = map(np.asarray, support_jit(corners, 0.003))
    assert contact.all() and mask.sum() == 6
    out = FEET_Y + HALF_W
    flat = np.array(
        [[HEEL, -out], [FRONT, -out], [TOE, -0.15], [TOE, 0.15], [FRONT, out], [HEEL, out]]
    )
    expected = flat @ rz[:2, :2].T + shift[:2]
    # Rotation moves the lowest-x vertex: the hull starts at the yawed right heel's corner (0) or
    # the left heel's (5), whichever now has the lowest x; compare as a cyclic sequence.
    first = int(np.argmin(expected[:, 0]))
    np.testing.assert_allclose(vertices[:6], np.roll(expected, -first, axis=0), atol=2e-5)


def test_support_polygon_in_the_air():
    corners = geometry.sole_corners_world(*_flat_feet(1.0, 1.0))
    vertices, mask, contact = map(np.asarray, support_jit(corners, 0.003))
    assert not contact.any() and not mask.any()
    np.testing.assert_array_equal(vertices, 0.0)


# --- centre of pressure -------------------------------------------------------------------------


def test_centre_of_pressure_hand_values():
    pos = jnp.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 2.0, 0.0], [5.0, 5.0, 0.0]])
    # Weights 1, 3, 0 (inactive slot) and a negative one, which must be ignored.
    force = jnp.array([1.0, 3.0, 0.0, -10.0])
    cop, has = geometry.centre_of_pressure(pos, force, jnp.array([9.0, 9.0]))
    np.testing.assert_allclose(cop, [0.75, 0.0], atol=1e-7)
    assert bool(has)
    force = jnp.array([2.0, 0.0, 2.0, 0.0])
    cop, _ = geometry.centre_of_pressure(pos, force, jnp.array([9.0, 9.0]))
    np.testing.assert_allclose(cop, [0.0, 1.0], atol=1e-7)


def test_centre_of_pressure_fallback():
    pos = jnp.ones((4, 3))
    for force in (jnp.zeros(4), jnp.array([0.0, -1.0, 1e-9, 0.0])):
        cop, has = geometry.centre_of_pressure(pos, force, jnp.array([0.25, -0.5]))
        np.testing.assert_array_equal(cop, [0.25, -0.5])
        assert not bool(has)


# --- jit and vmap -------------------------------------------------------------------------------


def test_jit_and_vmap_match_unbatched():
    rng = np.random.default_rng(6)
    b = 4
    polys = np.stack([_random_polygon(rng, 9, convex=False) for _ in range(b)]).astype(np.float32)
    masks = np.arange(9)[None, :] < rng.integers(2, 10, (b, 1))
    pts = rng.uniform(-1, 1, (b, 2)).astype(np.float32)
    batched = jax.jit(jax.vmap(geometry.pnpoly))(pts, polys, masks)
    single = [bool(geometry.pnpoly(pts[i], polys[i], masks[i])) for i in range(b)]
    np.testing.assert_array_equal(batched, single)

    # Support polygons over a batch of random foot poses near the floor.
    pos = np.stack([np.array([[0.0, FEET_Y, SOLE_BOTTOM], [0.1, -FEET_Y, SOLE_BOTTOM]])] * b)
    pos = (pos + rng.normal(0, [0.05, 0.05, 0.004], (b, 2, 3))).astype(np.float32)
    rot = np.stack([[_rot_x(a) for a in pair] for pair in rng.normal(0, 0.05, (b, 2))])
    rot = rot.astype(np.float32)

    def support(p, r):
        return geometry.support_polygon(geometry.sole_corners_world(p, r), 0.003)

    out_b = jax.jit(jax.vmap(support))(pos, rot)
    for i in range(b):
        for got, want in zip(out_b, support(pos[i], rot[i]), strict=True):
            np.testing.assert_allclose(np.asarray(got[i]), np.asarray(want), atol=1e-6)

    contact_pos = rng.normal(size=(b, 6, 3)).astype(np.float32)
    force = rng.uniform(-1, 3, (b, 6)).astype(np.float32)
    force[0] = 0.0
    fallback = rng.normal(size=(b, 2)).astype(np.float32)
    cop_b, has_b = jax.jit(jax.vmap(geometry.centre_of_pressure))(contact_pos, force, fallback)
    for i in range(b):
        cop, has = geometry.centre_of_pressure(contact_pos[i], force[i], fallback[i])
        np.testing.assert_allclose(cop_b[i], cop, rtol=1e-6)
        assert bool(has_b[i]) == bool(has)
    assert not bool(has_b[0])

    # The hull under jit alone (eager vs compiled) on one random set.
    pts12 = rng.normal(size=(12, 2)).astype(np.float32)
    valid = rng.random(12) < 0.8
    for got, want in zip(hull_jit(pts12, valid), geometry.convex_hull(pts12, valid), strict=True):
        np.testing.assert_array_equal(got, want)


def test_hull_independent_of_input_order():
    # Every 7th of the 120 orderings of a square and its centre.
    square = [[0, 0], [2, 0], [2, 2], [0, 2], [1, 1]]
    for perm in itertools.islice(itertools.permutations(square), 0, 120, 7):
        np.testing.assert_array_equal(_hull(list(perm)), [[0, 0], [2, 0], [2, 2], [0, 2]])
