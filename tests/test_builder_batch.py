"""The batched builder gives the bits of the one-by-one builder: ``ModelBuilder.add_bodies``
against m calls of ``add_body``, and the per-vertex-count mass properties against one polygon
at a time (what a million-subgrain model is built with, in seconds instead of minutes)."""

import numpy as np
import pytest
from scenes import ngon, rect

from gouge_warp.laws import ContactLaw
from gouge_warp.model import ContactOptions, ModelBuilder, polygon_properties, polygon_properties_batch

A = 20e-6
LAW = ContactLaw(k_n=1e15, k_t=1e15, k_bond=1e15, t_bond=1e8, c_bond=1e8)


def polygons(rng, m, n, far):
    """m star-shaped polygons of n vertices (CCW), radius ~A, centres ~``far`` m from the origin."""
    ang = 2 * np.pi * (np.arange(n) + rng.uniform(0, 0.8, (m, n))) / n
    r = A * rng.uniform(0.6, 1.0, (m, n))
    c = far + rng.uniform(-50 * A, 50 * A, (m, 1, 2))
    return c + np.stack([r * np.cos(ang), r * np.sin(ang)], axis=2)


def test_batched_mass_properties_are_the_one_by_one_bits():
    rng = np.random.default_rng(3)
    for n in (3, 6, 9, 17, 40):  # (numpy sums more than 8 terms pairwise: both ways must agree)
        for far in (0.0, 0.37):
            v = polygons(rng, 25, n, far)
            area, centroid, j = polygon_properties_batch(v)
            for k in range(len(v)):
                a1, c1, j1 = polygon_properties(v[k])
                assert (a1, j1) == (area[k], j[k]) and np.array_equal(c1, centroid[k])
                assert a1 > 0 and j1 > 0


def shape(k):
    """Body k of a row of touching cells A wide: squares (4 vertices) and, at odd k, houses (a
    fifth vertex, the roof's apex), so the row holds two vertex counts out of body order."""
    x0, x1 = k * A, (k + 1) * A
    if k % 2:
        return np.array([(x0, 0), (x1, 0), (x1, A), (0.5 * (x0 + x1), 1.3 * A), (x0, A)])
    return np.array([(x0, 0), (x1, 0), (x1, A), (x0, A)])


def scene(batched, periodic=False):
    """A row of 12 touching bodies bonded to their neighbours over a wall, added one by one or
    in batches (a run of one vertex count each, in body order), then 8 squares at once."""
    b = ModelBuilder(periodic_x=(0.0, 20 * A) if periodic else None)
    vel = [(0.1 * k, -0.2, 30.0 * k) for k in range(12)]
    if batched:
        for k in range(12):
            b.add_bodies(shape(k)[None], density=2000.0 + k, velocity=vel[k][:2], angular_velocity=vel[k][2],
                         grain=k // 3)
        b.add_bodies(np.stack([shape(2 * j) + (0, 2 * A) for j in range(8)]), density=2500.0,
                     velocity=np.array([[0.0, 1.0 * j] for j in range(8)]), grain=np.arange(8))
    else:
        for k in range(12):
            b.add_body(shape(k), density=2000.0 + k, velocity=vel[k][:2], angular_velocity=vel[k][2], grain=k // 3)
        for j in range(8):
            b.add_body(shape(2 * j) + (0, 2 * A), density=2500.0, velocity=(0.0, 1.0 * j), grain=j)
    b.add_wall(np.array([(0, -A), (20 * A, -A), (20 * A, 0), (0, 0)]), name="floor", periodic_span=periodic)
    b.add_bonds([(k, k + 1) for k in range(11)])
    return b


def model_arrays(m):
    return {k: v for k, v in vars(m).items() if isinstance(v, np.ndarray)}


def test_add_bodies_builds_the_model_add_body_builds():
    for periodic in (False, True):
        for spacing in (None, 0.4 * A):  # nodes at the vertices (batched) and evenly spaced (one by one)
            opt = ContactOptions(node_spacing=spacing)
            one, many = (scene(batched, periodic).finalize(LAW, device="cpu", options=opt) for batched in (False, True))
            a, b = model_arrays(one), model_arrays(many)
            assert a.keys() == b.keys() and len(a) > 25
            for k in a:
                assert a[k].dtype == b[k].dtype and np.array_equal(a[k], b[k]), k
            assert one.n_bonds == many.n_bonds > 0 and one.body_names == many.body_names
            assert (one.dt_critical, one.median_segment, one.inflate) == (many.dt_critical, many.median_segment,
                                                                          many.inflate)


def test_use_vertices_checks_the_distance_only_when_asked():
    b = ModelBuilder()
    square = np.array([[0.0, 0.0], [1e-5, 0.0], [1e-5, 1e-5], [0.0, 1e-5]])
    b.add_body(square)
    moved = square + 2e-7
    with pytest.raises(ValueError, match=r"body 0: the stored polygon is 2e-07 m from this sample's"):
        b.use_vertices(moved, [0, 4])
    assert b.use_vertices(moved, [0, 4], tolerance=None) == pytest.approx(2e-7)
    assert np.array_equal(b.bodies[0].vertices, moved)
    with pytest.raises(ValueError, match="3 vertices stored, 4 in this sample"):
        b.use_vertices(moved[:3], [0, 3], tolerance=None)
