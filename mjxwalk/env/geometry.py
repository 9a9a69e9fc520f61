"""Planar contact geometry: point in polygon, convex hull, the feet's support polygon, the CoP.

Every function is pure ``jnp`` on one unbatched robot, with fixed shapes, so it can be jitted and
vmapped over environments. Variable-size polygons are stored as fixed-size vertex arrays plus a
boolean mask: the valid vertices are packed at the front in hull order and padding rows are zero.
"""

from __future__ import annotations

import chex
import jax
import jax.numpy as jnp
from jax import lax

from mjxwalk.atlas import FOOT_CORNERS, NUM_FOOT_CORNERS

# Total normal force (N) at or below which there is no contact to take a centre of pressure of.
COP_FORCE_EPS = 1e-6


def _next_valid(mask: jax.Array) -> jax.Array:
    """For each index ``i``, the next valid index after ``i``, cyclically (int32 (N,)).

    Works for any mask, packed or not; an index whose only valid index is itself maps to itself.
    """
    n = mask.shape[0]
    idx = jnp.arange(n)
    # Cyclic distance from i forward to j, in 1..n (j == i is n: the farthest, so chosen last).
    ahead = (idx[None, :] - idx[:, None] - 1) % n + 1
    return jnp.argmin(jnp.where(mask[None, :], ahead, n + 1), axis=1)


def pnpoly(point: jax.Array, vertices: jax.Array, mask: jax.Array) -> jax.Array:
    """Whether ``point`` is inside the polygon of the valid ``vertices`` (W. R. Franklin's PNPoly).

    A horizontal ray from the point towards +x crosses the polygon's edges; the point is inside when
    it crosses an odd number of them. The polygon's edges are ``(i, next_valid(i))`` over the valid
    vertices ``i``, where ``next_valid(i)`` is the next valid index after ``i`` (cyclically). Masked
    (padding) vertices are thus skipped: with the valid vertices packed first, the closing edge goes
    from the last valid vertex back to the first. The polygon may be non-convex (but should be
    simple). Points exactly on an edge may fall either way.

    Args:
        point: (2,) query xy.
        vertices: (N, 2) polygon vertices in boundary order (either orientation).
        mask: (N,) bool, True for the valid vertices.

    Returns:
        bool scalar; False when fewer than 3 vertices are valid.
    """
    point, vertices, mask = jnp.asarray(point), jnp.asarray(vertices), jnp.asarray(mask)
    chex.assert_shape(point, (2,))
    chex.assert_rank(vertices, 2)
    chex.assert_shape(mask, (vertices.shape[0],))
    px, py = point[0], point[1]
    xi, yi = vertices[:, 0], vertices[:, 1]
    j = _next_valid(mask)
    xj, yj = xi[j], yi[j]
    straddles = (yi > py) != (yj > py)
    # Only straddling edges are used, and they have yj != yi; the others get a harmless 1 so that
    # no NaN/inf is formed (it would poison gradients and trip debug-nans).
    dy = jnp.where(straddles, yj - yi, 1.0)
    x_cross = xi + (xj - xi) * (py - yi) / dy
    crosses = mask & straddles & (px < x_cross)
    odd = (jnp.sum(crosses) % 2) == 1
    return odd & (jnp.sum(mask) >= 3)


def convex_hull(
    points: jax.Array, valid: jax.Array, tol: float = 1e-6
) -> tuple[jax.Array, jax.Array]:
    """The convex hull of the valid ``points``, by a fixed-length gift wrapping (Jarvis march).

    The hull starts at the valid point of lowest x (then lowest y) and runs counter-clockwise. Each
    of the P steps picks, from the current vertex c, the point q that has no valid point strictly
    to its right (seen along c -> q), taking the farthest one when several are collinear with c, so
    points on a hull edge are not vertices. Points within ``eps`` of c count as duplicates of it
    and points within ``eps`` of the line c -> q as on it, where ``eps = tol * (extent + size)``,
    ``extent`` being the largest distance of a valid point from the start and ``size`` the largest
    absolute valid coordinate. The ``size`` term keeps ``eps`` above the float32 rounding of the
    inputs (a few ulps of the coordinates) far from the origin, where a tolerance relative to the
    extent alone could leave no candidate passing. With 0, 1 or 2 distinct valid points those are
    returned (no polygon), and an all-collinear set gives its two end points. Cost: P steps of a
    (P, P) cross-product matrix.

    Args:
        points: (P, 2) xy.
        valid: (P,) bool, which points take part.
        tol: collinearity/duplicate tolerance, relative to ``extent + size`` (see above).

    Returns:
        vertices: (P, 2) hull vertices packed at the front in counter-clockwise order; padding zero.
        mask: (P,) bool, True for the ``h`` leading rows that are vertices.
    """
    points, valid = jnp.asarray(points), jnp.asarray(valid)
    chex.assert_shape(points, (None, 2))
    chex.assert_shape(valid, (points.shape[0],))
    n = points.shape[0]
    inf = jnp.asarray(jnp.inf, points.dtype)

    # Lowest x, ties broken by lowest y: an extreme point, so certainly a vertex.
    min_x = jnp.min(jnp.where(valid, points[:, 0], inf))
    lowest = valid & (points[:, 0] == min_x)
    start = jnp.argmin(jnp.where(lowest, points[:, 1], inf))
    extent = jnp.max(jnp.where(valid, jnp.linalg.norm(points - points[start], axis=1), 0.0))
    size = jnp.max(jnp.where(valid[:, None], jnp.abs(points), 0.0))
    eps = tol * (extent + size)

    def next_vertex(c):
        v = points - points[c]  # (P, 2) offsets from the current vertex
        dist = jnp.linalg.norm(v, axis=1)
        # cross[q, r] > 0: r lies to the left of the ray c -> q.
        cross = v[:, None, 0] * v[None, :, 1] - v[:, None, 1] * v[None, :, 0]
        band = eps * dist[:, None]  # |cross| / |c q| is r's distance from the line c -> q
        on_line = jnp.abs(cross) <= band
        ok = ~valid[None, :] | (cross > band) | (on_line & (dist[None, :] <= dist[:, None]))
        good = valid & (dist > eps) & jnp.all(ok, axis=1)
        # Exact duplicates of the chosen point are equally good; argmax takes the first of them.
        return jnp.argmax(good), jnp.any(good)

    def step(carry, _):
        current, done, visited = carry
        write = ~done
        row = jnp.where(write, points[current], 0.0)
        visited = visited.at[current].set(visited[current] | write)
        nxt, found = next_vertex(current)
        # Stop on closing the loop, on no candidate (a single distinct point), or, as a guard
        # against tolerance edge cases, on reaching a vertex already taken.
        done = done | ~found | (nxt == start) | visited[nxt]
        return (nxt, done, visited), (row, write)

    init = (start, ~jnp.any(valid), jnp.zeros(n, bool))
    _, (vertices, mask) = lax.scan(step, init, None, length=n)
    return vertices, mask


def sole_corners_world(foot_pos: jax.Array, foot_rot: jax.Array) -> jax.Array:
    """World positions of both feet's footprint corners.

    Args:
        foot_pos: (2, 3) world positions of the left and right foot bodies (MuJoCo ``xpos``).
        foot_rot: (2, 3, 3) their world rotations (MuJoCo ``xmat`` reshaped to (3, 3)): columns
            are the body axes in world coordinates, so ``world = pos + rot @ local``.

    Returns:
        (12, 3): the left foot's 6 corners (``atlas.FOOT_CORNERS`` order), then the right foot's 6.
    """
    foot_pos, foot_rot = jnp.asarray(foot_pos), jnp.asarray(foot_rot)
    chex.assert_shape(foot_pos, (2, 3))
    chex.assert_shape(foot_rot, (2, 3, 3))
    local = jnp.asarray(FOOT_CORNERS, foot_pos.dtype)
    world = foot_pos[:, None, :] + jnp.einsum("fij,cj->fci", foot_rot, local)
    return world.reshape(2 * NUM_FOOT_CORNERS, 3)


def support_polygon(
    corners_world: jax.Array, contact_height: float | jax.Array
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """The support polygon: the convex hull of the footprint corners that touch the floor.

    The floor is z = 0. A corner counts as touching when its world z <= ``contact_height``; a small
    positive height (a few mm) is needed because loaded feet sink slightly into MuJoCo's soft floor
    and a foot resting on an edge has its other corners just above it.

    Args:
        corners_world: (K, 3) world corners, e.g. ``sole_corners_world``'s (12, 3).
        contact_height: height (m) at or below which a corner is in contact.

    Returns:
        vertices: (K, 2) hull vertices, counter-clockwise, packed at the front; padding zero.
        mask: (K,) bool, True for the hull vertices (fewer than 3: no polygon).
        corner_contact: (K,) bool, which corners are in contact.
    """
    corners_world = jnp.asarray(corners_world)
    chex.assert_shape(corners_world, (None, 3))
    corner_contact = corners_world[:, 2] <= contact_height
    vertices, mask = convex_hull(corners_world[:, :2], corner_contact)
    return vertices, mask, corner_contact


def centre_of_pressure(
    contact_pos: jax.Array, normal_force: jax.Array, fallback_xy: jax.Array
) -> tuple[jax.Array, jax.Array]:
    """The centre of pressure: the normal-force-weighted mean xy of the contact points.

    Only contacts with a positive normal force count (inactive contact slots carry zero, and a
    negative value is not a push on the floor).

    Args:
        contact_pos: (C, 3) world contact points.
        normal_force: (C,) normal force of each contact (N).
        fallback_xy: (2,) what to return without contact; the caller passes the centre of mass's
            ground projection.

    Returns:
        cop_xy: (2,) the centre of pressure, or ``fallback_xy`` when the total normal force is at
            most ``COP_FORCE_EPS``.
        has_contact: bool scalar, whether there was force to weigh.
    """
    contact_pos, normal_force = jnp.asarray(contact_pos), jnp.asarray(normal_force)
    fallback_xy = jnp.asarray(fallback_xy)
    chex.assert_shape(contact_pos, (None, 3))
    chex.assert_shape(normal_force, (contact_pos.shape[0],))
    chex.assert_shape(fallback_xy, (2,))
    weight = jnp.maximum(normal_force, 0.0)
    total = jnp.sum(weight)
    has_contact = total > COP_FORCE_EPS
    # Divide by 1 when there is no force so the unused branch stays finite.
    cop = weight @ contact_pos[:, :2] / jnp.where(has_contact, total, 1.0)
    return jnp.where(has_contact, cop, fallback_xy), has_contact
