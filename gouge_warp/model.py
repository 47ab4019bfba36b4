"""Model and ModelBuilder: rigid polygons, walls, bond topology, contact options.

The builder collects bodies on the host (numpy, float64) and ``finalize`` turns them into a
static :class:`Model` on one Warp device. What never changes during a run lives here: body
shapes (contour nodes and segments in the body frame), masses and inertias, which bodies are
walls, the bond table, the grid layout and the contact-law constants. The dynamic part is the
:class:`~gouge_warp.state.State`; what a scene drives is the :class:`~gouge_warp.state.Control`.

Units: SI throughout (m, kg per metre of depth, s, N per metre of depth, Pa).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from types import SimpleNamespace

import numpy as np
import warp as wp

from .declared import Field, warp_dtype
from .detection import detect_contacts
from .device import resolve_device
from .errors import GeometryError
from .kernels.broadphase import grid_struct
from .kernels.contact_law import law_struct
from .kernels.data import fill, structs_for
from .kernels.integrate import control_structs, node_frames
from .kernels.narrowphase import TIE_EPS, detection_struct
from .kernels.types import STATUS_SIZE, types_for
from .laws import ContactLaw
from .state import Control, State  # (state.py never imports this module: no import circle)

DEFAULT_DENSITY = 2700.0  # kg/m^3 (quartz)


def polygon_properties(vertices: np.ndarray) -> tuple[float, np.ndarray, float]:
    """Signed area (m^2), centroid (m) and polar second moment about the centroid (m^4).

    Exact for any simple polygon (shoelace sums); positive area means counter-clockwise.
    """
    area, centroid, j_c = polygon_properties_batch(np.asarray(vertices, np.float64)[None])
    return float(area[0]), centroid[0], float(j_c[0])


def polygon_properties_batch(vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`polygon_properties` of m polygons of the same vertex count at once, vertices
    (m, n, 2) in m: areas (m,), centroids (m, 2), polar moments (m,). The same arithmetic, so
    one polygon gives the same bits either way (a million-body model is built in seconds)."""
    x, y = vertices[:, :, 0], vertices[:, :, 1]
    # work relative to the first vertex: round-off stays small far from the origin
    x0, y0 = x[:, :1], y[:, :1]
    x, y = x - x0, y - y0
    xn, yn = np.roll(x, -1, axis=1), np.roll(y, -1, axis=1)
    cross = x * yn - xn * y
    area = 0.5 * cross.sum(axis=1)
    zero = area == 0.0
    six_a = np.where(zero, 1.0, 6.0 * area)[:, None]  # (a zero-area polygon: its first vertex, 0)
    cx = ((x + xn) * cross).sum(axis=1, keepdims=True) / six_a
    cy = ((y + yn) * cross).sum(axis=1, keepdims=True) / six_a
    ixx = ((y * y + y * yn + yn * yn) * cross).sum(axis=1) / 12.0
    iyy = ((x * x + x * xn + xn * xn) * cross).sum(axis=1) / 12.0
    j_origin = ixx + iyy
    j_c = j_origin - area * (cx[:, 0] * cx[:, 0] + cy[:, 0] * cy[:, 0])
    centroid = np.concatenate([cx + x0, cy + y0], axis=1)
    centroid[zero] = np.concatenate([x0, y0], axis=1)[zero]
    return np.where(zero, 0.0, area), centroid, np.where(zero, 0.0, j_c)


def validate_polygon(vertices, name: str) -> np.ndarray:
    """Return the vertices as an (n, 2) float64 array or raise GeometryError naming the body."""
    v = np.asarray(vertices, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != 2 or v.shape[0] < 3:
        raise GeometryError(f"{name}: vertices must be an (n >= 3, 2) array, got shape {v.shape}")
    if not np.all(np.isfinite(v)):
        raise GeometryError(f"{name}: vertices contain NaN or inf")
    if np.allclose(v[0], v[-1]) and v.shape[0] > 3:
        v = v[:-1]  # a closing vertex repeating the first one is tolerated
    edges = np.roll(v, -1, axis=0) - v
    lengths = np.hypot(edges[:, 0], edges[:, 1])
    scale = max(float(np.ptp(v[:, 0])), float(np.ptp(v[:, 1])), 1e-300)
    if np.any(lengths <= 1e-9 * scale):
        k = int(np.argmin(lengths))
        raise GeometryError(f"{name}: duplicate consecutive vertices at index {k} (zero-length edge)")
    import shapely

    area, _, _ = polygon_properties(v)
    poly = shapely.Polygon(v)
    tiny = 1e-12 * scale * scale
    # Crossing edges first: the signed area of a bow-tie is the difference of its lobes, so it
    # can be zero or negative, and "zero area" or "clockwise" would be the wrong diagnosis.
    if not poly.is_valid and shapely.make_valid(poly).area > tiny:
        raise GeometryError(f"{name}: polygon is not simple ({shapely.is_valid_reason(poly)})")
    if abs(area) <= tiny:
        raise GeometryError(f"{name}: polygon has zero area")
    if area < 0:
        raise GeometryError(f"{name}: vertices are clockwise; give them counter-clockwise")
    if not poly.is_valid:
        raise GeometryError(f"{name}: polygon is not simple ({shapely.is_valid_reason(poly)})")
    return v


def _subdivide(vertices: np.ndarray, spacing: float | None) -> tuple[np.ndarray, np.ndarray]:
    """Contour nodes: the vertices plus evenly spaced nodes on edges longer than ``spacing``.

    Returns (nodes, edge_of_node): edge_of_node[k] is the polygon edge the segment starting at
    node k lies on.
    """
    nodes, edge_of = [], []
    n = len(vertices)
    for k in range(n):
        p, q = vertices[k], vertices[(k + 1) % n]
        m = 1 if not spacing else max(1, int(math.ceil(np.hypot(*(q - p)) / spacing - 1e-9)))
        for j in range(m):
            nodes.append(p + (q - p) * (j / m))
            edge_of.append(k)
    return np.array(nodes), np.array(edge_of, dtype=np.int64)


def _member(values: np.ndarray, keys: np.ndarray) -> np.ndarray:
    """np.isin(values, keys) for integer keys, by a binary search in the sorted keys (np.isin
    hashes or sorts both arrays: seconds for the million-body models)."""
    keys = np.sort(keys)
    if not len(keys):
        return np.zeros(len(values), dtype=bool)
    at = np.minimum(np.searchsorted(keys, values), len(keys) - 1)
    return keys[at] == values


@dataclass
class BodySpec:
    vertices: np.ndarray  # world coordinates at angle 0, CCW, m
    density: float  # kg/m^3
    velocity: tuple[float, float, float]  # vx, vy (m/s), omega (rad/s)
    kinematic: bool
    grain: int
    name: str
    motion: str = "dynamic"  # dynamic | fixed | velocity | servo
    periodic_span: bool = False
    open_edges: tuple[int, ...] = ()


@dataclass(frozen=True)
class ContactOptions:
    """Numerical options of contact detection.

    node_spacing: extra contour nodes on subgrain edges longer than this, m (None: vertices only).
    wall_node_spacing: node spacing on walls, m (None: the median subgrain segment length), so that a
        wall node's contact length is comparable with a subgrain's.
    skin: broadphase skin, m (None: 0.1 x the median subgrain segment length).
    contact_margin: free-contact detection distance beyond touching, m (None: 2 % of the median
        subgrain segment length); bonded models add the largest bond opening.
    slots_per_node: contact slots per node (partner bodies a node can touch at once).
    cell_capacity: segments per grid cell (None: eight times the initial maximum, at least 128).
    node_list_capacity: segments each node keeps in its own candidate list, made from its cell at
        every grid rebuild (0: no lists, every node reads its whole cell each step). A node whose
        list would overflow reads its cell until the next rebuild: the capacity changes the
        speed, never the result.
    overlap_fraction: an overlap deeper than this fraction of the median subgrain size stops the
        run (tunnelling guard); candidates 1.5 times deeper are not contacts at all.
    corner_wedge: a free contact's wedge measured against both sides of each convex corner of
        the partner segment (the min of their depths: continuous where P crosses the corner's
        bisector; docs/model.md) instead of against the segment's own line, cut at the corner.
        Off by default (a prototype: every corner-on-corner contact changes with it).
    """

    node_spacing: float | None = None
    wall_node_spacing: float | None = None
    skin: float | None = None
    contact_margin: float | None = None
    slots_per_node: int = 4
    cell_capacity: int | None = None
    node_list_capacity: int = 16
    overlap_fraction: float = 0.2
    corner_wedge: bool = False

    def __post_init__(self):
        if not (isinstance(self.overlap_fraction, (int, float)) and 0 < self.overlap_fraction <= 0.5):
            raise ValueError(f"overlap_fraction must be in (0, 0.5], got {self.overlap_fraction!r}")
        for name in ("node_spacing", "wall_node_spacing", "skin", "contact_margin"):
            v = getattr(self, name)
            if v is not None and not (np.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a positive length in m or None, got {v!r}")
        if not (isinstance(self.slots_per_node, (int, np.integer)) and 1 <= self.slots_per_node <= 16):
            raise ValueError(f"slots_per_node must be an integer in [1, 16], got {self.slots_per_node!r}")
        if self.cell_capacity is not None and not (
            isinstance(self.cell_capacity, (int, np.integer)) and 4 <= self.cell_capacity <= 4096
        ):
            raise ValueError(f"cell_capacity must be an integer in [4, 4096] or None, got {self.cell_capacity!r}")
        if not (isinstance(self.node_list_capacity, (int, np.integer)) and 0 <= self.node_list_capacity <= 256):
            raise ValueError(f"node_list_capacity must be an integer in [0, 256] (0: no node lists), got "
                             f"{self.node_list_capacity!r}")


def local_to_world(local: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Body-frame points (n, 2) in world coordinates (m) at the pose q = (x, y, angle)."""
    c, s = math.cos(q[2]), math.sin(q[2])
    return np.stack([q[0] + c * local[:, 0] - s * local[:, 1], q[1] + s * local[:, 0] + c * local[:, 1]], 1)


class ModelBuilder:
    """Collects bodies, walls and bonds, then finalizes them into a :class:`Model`.

    gravity: (gx, gy) in m/s^2 (off by default, as in every reference scene).
    periodic_x: (x0, length) in m to make the domain periodic along x, else None.
    """

    def __init__(self, gravity=(0.0, 0.0), periodic_x: tuple[float, float] | None = None):
        self.gravity = tuple(float(g) for g in gravity)
        if len(self.gravity) != 2 or not all(np.isfinite(self.gravity)):
            raise ValueError(f"gravity must be two finite numbers (m/s^2), got {gravity!r}")
        if periodic_x is not None:
            x0, length = float(periodic_x[0]), float(periodic_x[1])
            if not (np.isfinite(x0) and np.isfinite(length) and length > 0):
                raise ValueError(f"periodic_x must be (x0, length > 0) in m, got {periodic_x!r}")
            periodic_x = (x0, length)
        self.periodic_x = periodic_x
        self.bodies: list[BodySpec] = []
        self.bond_pairs: list[tuple[int, int]] = []
        self.domain: tuple[float, float, float, float] | None = None

    # -- bodies -----------------------------------------------------------------------------
    def add_body(self, vertices, density: float = DEFAULT_DENSITY, velocity=(0.0, 0.0),
                 angular_velocity: float = 0.0, grain: int = -1, name: str | None = None) -> int:
        """Add a dynamic rigid polygon (world vertices, CCW, m); returns its body index."""
        idx = len(self.bodies)
        name = name or f"body {idx}"
        if not (np.isfinite(density) and density > 0):
            raise ValueError(f"density of {name} must be in (0, inf) kg/m^3, got {density!r}")
        v = validate_polygon(vertices, name)
        vel = (float(velocity[0]), float(velocity[1]), float(angular_velocity))
        self.bodies.append(BodySpec(v, float(density), vel, False, int(grain), name))
        return idx

    def add_bodies(self, vertices, density=DEFAULT_DENSITY, velocity=(0.0, 0.0), angular_velocity=0.0,
                   grain=-1) -> np.ndarray:
        """Add m dynamic polygons of the same vertex count at once: vertices (m, n, 2) in m (world,
        CCW); density (kg/m^3), velocity (m/s, (2,) or (m, 2)), angular_velocity (rad/s) and
        grain each one value for all or one per body. Returns their body indices.

        The same bodies as m calls of :meth:`add_body`, checked together: a million bodies take
        seconds, not minutes. Where any check fails, the bodies are added one by one, so the
        error names the first bad body as add_body would (and none of them is added)."""
        v = np.array(vertices, dtype=np.float64)  # (a copy: the bodies keep views of it)
        if v.ndim != 3 or v.shape[2] != 2 or v.shape[1] < 3:
            raise GeometryError(f"add_bodies: vertices must be an (m, n >= 3, 2) array, got shape {v.shape}")
        m = len(v)

        def per_body(x, name: str, shape: tuple, dtype=np.float64):
            try:
                return np.broadcast_to(np.asarray(x, dtype=dtype), shape)
            except (ValueError, TypeError):
                raise ValueError(f"add_bodies: {name} must be one value or one per body, shape {shape[1:] or '()'} or "
                                 f"{shape}, got {np.shape(x)}") from None

        dens, vel = per_body(density, "density", (m,)), per_body(velocity, "velocity", (m, 2))
        omega = per_body(angular_velocity, "angular_velocity", (m,))
        grains = per_body(grain, "grain", (m,), np.int64)
        if not self._polygons_valid(v) or not np.all(np.isfinite(dens) & (dens > 0)):
            before = len(self.bodies)
            try:
                for k in range(m):
                    self.add_body(v[k], float(dens[k]), tuple(vel[k]), float(omega[k]), int(grains[k]))
            except Exception:
                del self.bodies[before:]
                raise
            return np.arange(before, len(self.bodies))
        start = len(self.bodies)
        self.bodies.extend(BodySpec(v[k], float(dens[k]), (float(vel[k, 0]), float(vel[k, 1]), float(omega[k])), False,
                                    int(grains[k]), f"body {start + k}") for k in range(m))
        return np.arange(start, start + m)

    @staticmethod
    def _polygons_valid(v: np.ndarray) -> bool:
        """Whether every polygon of v (m, n, 2) passes validate_polygon unchanged (finite, no
        repeated closing vertex, no zero-length edge, positive area, simple)."""
        import shapely

        if not np.all(np.isfinite(v)):
            return False
        if np.any(np.all(np.isclose(v[:, 0], v[:, -1]), axis=1)):
            return False  # (validate_polygon drops a closing vertex: the one-by-one path does that)
        edges = np.roll(v, -1, axis=1) - v
        lengths = np.hypot(edges[..., 0], edges[..., 1])
        scale = np.maximum(np.maximum(np.ptp(v[..., 0], axis=1), np.ptp(v[..., 1], axis=1)), 1e-300)
        if np.any(lengths <= 1e-9 * scale[:, None]):
            return False
        area, _, _ = polygon_properties_batch(v)
        if np.any(area <= 1e-12 * scale * scale):
            return False
        return bool(np.all(shapely.is_valid(shapely.polygons(v))))

    def add_wall(self, vertices, motion: str = "fixed", velocity=(0.0, 0.0), angular_velocity: float = 0.0,
                 name: str | None = None, periodic_span: bool = False, density: float = DEFAULT_DENSITY) -> int:
        """Add a rigid wall (a kinematic polygon) and return its body index.

        motion: "fixed", "velocity" (imposed velocity, see Control) or "servo" (force-driven
        translational degrees of freedom, see Control.set_servo).
        periodic_span: the wall spans the periodic period exactly; its two vertical end edges
        at the seam are internal (the wall meets its own image) and take no part in contact.
        """
        idx = len(self.bodies)
        name = name or f"wall {idx}"
        if motion not in ("fixed", "velocity", "servo"):
            raise ValueError(f"motion of {name} must be 'fixed', 'velocity' or 'servo', got {motion!r}")
        v = validate_polygon(vertices, name)
        open_edges: tuple[int, ...] = ()
        if periodic_span:
            if self.periodic_x is None:
                raise ValueError(f"{name}: periodic_span needs a periodic model (periodic_x)")
            span = float(np.ptp(v[:, 0]))
            if not math.isclose(span, self.periodic_x[1], rel_tol=1e-9, abs_tol=1e-15):
                raise GeometryError(f"{name}: periodic_span wall is {span:g} m wide, the period is {self.periodic_x[1]:g} m")
            xmin, xmax = v[:, 0].min(), v[:, 0].max()
            tol = 1e-9 * span
            nxt = np.roll(v, -1, axis=0)
            open_edges = tuple(
                int(k) for k in range(len(v))
                if (abs(v[k, 0] - xmin) < tol and abs(nxt[k, 0] - xmin) < tol)
                or (abs(v[k, 0] - xmax) < tol and abs(nxt[k, 0] - xmax) < tol)
            )
        vel = (float(velocity[0]), float(velocity[1]), float(angular_velocity))
        if motion == "fixed":
            vel = (0.0, 0.0, 0.0)
        self.bodies.append(BodySpec(v, float(density), vel, True, -1, name, motion, periodic_span, open_edges))
        return idx

    def use_vertices(self, vertices: np.ndarray, start: np.ndarray, tolerance: float | None = 1e-6) -> float:
        """Replace every body's polygon by the one a model built before was given (its
        ``input_vertices`` and ``input_vertex_start`` tables, e.g. from a checkpoint): a resume
        rebuilds exactly the model that wrote the checkpoint, even where this machine
        regenerates the sample otherwise (another numpy's last bits; the 70-grain shear sample,
        whose packing amplifies them, lands micrometres away). The bodies must be the same, in
        number and in vertex count. With ``tolerance``, they must also lie within that fraction
        of the sample's extent of this sample's polygons, or it raises, naming the body; None
        accepts any distance. Returns the largest distance, m."""
        vertices, start = np.asarray(vertices, np.float64).reshape(-1, 2), np.asarray(start, np.int64)
        if len(start) != len(self.bodies) + 1:
            raise ValueError(f"the stored geometry has {len(start) - 1} bodies, this sample {len(self.bodies)}")
        extent = float(np.ptp(vertices, axis=0).max()) if len(vertices) else 0.0
        worst = 0.0
        for k, s in enumerate(self.bodies):
            v = vertices[start[k]:start[k + 1]]
            if v.shape != s.vertices.shape:
                raise ValueError(f"{s.name}: {len(v)} vertices stored, {len(s.vertices)} in this sample")
            moved = float(np.abs(v - s.vertices).max(initial=0.0))
            if tolerance is not None and not moved <= tolerance * extent:
                raise ValueError(f"{s.name}: the stored polygon is {moved:.3g} m from this sample's (more than "
                                 f"{tolerance:g} of the extent, {extent:.3g} m): another sample, not round-off")
            worst = max(worst, moved)
            self.bodies[k] = replace(s, vertices=v.copy())
        return worst

    def use_contour_nodes(self, node_local: np.ndarray, start: np.ndarray, q0: np.ndarray) -> int:
        """Replace each body's polygon by the contour nodes (body frame, poses q0) of a model built
        before, where that body's nodes are its polygon's vertices (as many nodes as vertices: no
        subdivided contour); returns how many bodies were replaced. For a checkpoint that predates
        stored polygons, its model's tables recovered from the run file (the caller verifies them
        by hash, and the rebuilt model against them, so no closeness test is made here)."""
        node_local, q0 = np.asarray(node_local, np.float64).reshape(-1, 2), np.asarray(q0, np.float64).reshape(-1, 3)
        start = np.asarray(start, np.int64)
        if len(start) != len(self.bodies) + 1:
            raise ValueError(f"the stored contours have {len(start) - 1} bodies, this sample {len(self.bodies)}")
        replaced = 0
        for k, s in enumerate(self.bodies):
            loc = node_local[start[k]:start[k + 1]]
            if len(loc) != len(s.vertices):
                continue
            self.bodies[k] = replace(s, vertices=local_to_world(loc, q0[k]))
            replaced += 1
        return replaced

    def add_bonds(self, pairs) -> None:
        """Declare bonded pairs of dynamic bodies (i, j); contacts between them within gap_ini at
        the start become intact bonds."""
        p = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
        n = len(self.bodies)
        i, j = p[:, 0], p[:, 1]
        valid = (0 <= i) & (i < n) & (0 <= j) & (j < n) & (i != j)
        kinematic = np.array([s.kinematic for s in self.bodies], dtype=bool)
        wall = np.zeros(len(p), dtype=bool)
        wall[valid] = kinematic[i[valid]] | kinematic[j[valid]]
        if not valid.all() or wall.any():  # the first bad pair, and nothing added
            k = int(np.argmax(~valid | wall))
            if not valid[k]:
                raise ValueError(f"bond pair ({i[k]}, {j[k]}) must name two different existing bodies (0..{n - 1})")
            raise ValueError(f"bond pair ({i[k]}, {j[k]}): walls cannot be bonded")
        self.bond_pairs.extend(zip(np.minimum(i, j).tolist(), np.maximum(i, j).tolist()))

    def set_domain(self, x0: float, y0: float, x1: float, y1: float) -> None:
        """The region the bodies stay in during the run (m): it sizes the broadphase grid.
        Bodies outside it still collide correctly, only more slowly."""
        if not (x1 > x0 and y1 > y0):
            raise ValueError(f"domain must have x1 > x0 and y1 > y0, got {(x0, y0, x1, y1)}")
        self.domain = (float(x0), float(y0), float(x1), float(y1))

    # -- finalize ---------------------------------------------------------------------------
    def finalize(self, law: ContactLaw | None = None, device: str = "auto", precision: str = "float64",
                 options: ContactOptions | None = None) -> "Model":
        """Build the static Model on ``device`` ("cpu", "cuda", "cuda:N" or "auto").

        precision: "float64" (default) or "float32" for every position, velocity and force.
        """
        types_for(precision)  # validates the name
        law = law or ContactLaw()
        options = options or ContactOptions()
        if not self.bodies:
            raise ValueError("the model has no bodies")
        return Model._build(self, law, resolve_device(device), precision, options)


@dataclass(frozen=True)
class Table:
    """A host table of the Model (numpy, float64 or int): ``<name>_np`` on the Model.

    h5: its dataset name in run.h5 /model (None: not written there); packing: its name in a
    checkpoint's /packing group (None: not stored); fingerprint: the model fingerprint hash it
    enters ("geometry" or "bonds", in the order of TABLES; checkpoints store these hashes, so
    the order must not change).
    """

    name: str
    unit: str
    doc: str
    h5: str | None = None
    packing: str | None = None
    fingerprint: str | None = None


TABLES = (
    Table("node_local", "m", "contour nodes in the body frame (angle 0)", "node_local", "node_local", "geometry"),
    Table("body_node_start", "1", "nodes of body k: [start[k], start[k+1])", "body_node_start", "body_node_start",
          "geometry"),
    Table("node_body", "1", "body of each node", packing="node_body", fingerprint="geometry"),
    Table("body_kinematic", "1", "1 for walls, 0 for free bodies", "body_kinematic", "body_kinematic", "geometry"),
    Table("body_grain", "1", "grain of each body (-1: walls and loose bodies)", "body_grain", "body_grain",
          "geometry"),
    Table("q0", "m, m, rad", "initial centroid and angle", "body_position0", "q0", "geometry"),
    Table("body_mass", "kg/m", "mass per metre of depth", "body_mass", "body_mass", "geometry"),
    Table("body_inertia", "kg m", "polar moment of inertia per metre of depth", "body_inertia", "body_inertia",
          "geometry"),
    Table("qd0", "m/s, m/s, rad/s", "initial velocity", packing="qd0"),
    Table("body_area", "m^2", "polygon area", "body_area"),
    Table("body_radius", "m", "largest centroid-to-node distance"),
    Table("body_perimeter", "m", "contour length"),
    Table("node_next", "1", "next node of the same body: segment k runs from node k to node_next[k]"),
    Table("node_prev", "1", "previous node of the same body"),
    Table("node_normal_local", "1", "outward vertex normal in the body frame"),
    Table("seg_active", "1", "0 for the seam edges of a periodic wall"),
    Table("seg_length", "m", "segment length (0 where inactive)"),
    Table("bond_node", "1", "node carrying each bond", "bond_node", "bond_node", "bonds"),
    Table("bond_partner", "1", "partner body of each bond", packing="bond_partner", fingerprint="bonds"),
    Table("bond_gap0", "m", "reference gap of each bond", "bond_gap0", "bond_gap0", "bonds"),
    Table("bond_segment", "1", "partner segment (its first node) each bond was made on", "bond_segment",
          packing="bond_segment", fingerprint="bonds"),
    Table("bond_lc", "m", "contact length of each bond, fixed when it was made", "bond_lc", packing="bond_lc",
          fingerprint="bonds"),
    Table("bond_xi0", "m", "initial position of each bond's projection along its segment", "bond_xi0",
          packing="bond_xi0", fingerprint="bonds"),
    Table("bond_wedge", "1", "the half of the node's segments the bond's length leaves out (1 previous, 2 next, "
          "0 none): a wedge penalty once the bond is broken", "bond_wedge"),
    Table("bond_body_a", "1", "body of the bond's node", "bond_body_a"),
    Table("bond_body_b", "1", "partner body of the bond", "bond_body_b"),
    # The builder's own input, so that a resume on another machine (whose numpy may regenerate
    # the sample with other last bits) can rebuild exactly this model (scenarios/runner.py)
    Table("input_vertices", "m", "each body's polygon as given to the builder (world axes, angle 0), bodies "
          "one after the other", packing="input_vertices"),
    Table("input_vertex_start", "1", "vertices of body k: input_vertices[start[k]:start[k+1]]",
          packing="input_vertex_start"),
)

# Device arrays of the Model (static during a run; never checkpointed: a run rebuilds its model
# from the configuration and checks it against the checkpoint's fingerprint); the *0 arrays are
# the initial values a State clones. Bond arrays have one row when there are no bonds (Warp
# needs a non-empty array).
FIELDS = tuple(replace(f, checkpoint=False) for f in (
    Field("body_inv_mass", "scalar", "n_bodies", "1/(kg/m)", "inverse mass, 0 for walls"),
    Field("body_inv_inertia", "scalar", "n_bodies", "1/(kg m)", "inverse polar inertia, 0 for walls"),
    Field("body_kinematic", "int32", "n_bodies", "1", "1 for walls"),
    Field("body_radius", "scalar", "n_bodies", "m", "largest centroid-to-node distance"),
    Field("body_world", "int32", "n_bodies", "1", "the world of each body (0 in a single scene; Model.batch)"),
    Field("cell_world", "int32", "n_cells", "1", "the world of each grid cell"),
    Field("node_body", "int32", "n_nodes", "1", "body of each node"),
    Field("node_next", "int32", "n_nodes", "1", "next node (segment k runs from node k to node_next[k])"),
    Field("node_prev", "int32", "n_nodes", "1", "previous node"),
    Field("node_local", "vec2", "n_nodes", "m", "node position in the body frame"),
    Field("node_normal_local", "vec2", "n_nodes", "1", "outward vertex normal in the body frame"),
    Field("seg_active", "int32", "n_nodes", "1", "0 for the seam edges of a periodic wall"),
    Field("seg_length", "scalar", "n_nodes", "m", "segment length (0 where inactive)"),
    Field("body_node_first", "int32", "n_bodies", "1", "first node of each body (its nodes are consecutive)"),
    Field("body_node_count", "int32", "n_bodies", "1", "nodes of each body"),
    Field("bond_segment", "int32", "n_bond_rows", "1", "the partner segment each bond was made on"),
    Field("bond_gap0", "scalar", "n_bond_rows", "m", "reference gap of each bond"),
    Field("bond_lc", "scalar", "n_bond_rows", "m", "contact length of each bond, fixed when it was made"),
    Field("bond_xi0", "scalar", "n_bond_rows", "m", "initial projection along the bond's segment"),
    Field("bond_wedge", "int32", "n_bond_rows", "1", "the half the bond's length leaves out (1 prev, 2 next, 0 none)"),
    Field("body_q0", "vec3", "n_bodies", "m, m, rad", "initial poses"),
    Field("body_qd0", "vec3", "n_bodies", "m/s, m/s, rad/s", "initial velocities"),
    Field("node_offset0", "vec2", "n_nodes", "m", "initial node offsets (world axes)"),
    Field("node_normal0", "vec2", "n_nodes", "1", "initial vertex normals (world axes)"),
    Field("slot_partner0", "int32", "n_slots", "1", "initial slots: the intact bonds pre-filled"),
    Field("slot_bond0", "int32", "n_slots", "1", "initial slots' bond ids"),
    Field("bond_intact0", "int32", "n_bond_rows", "1", "initial bond flags (all intact)"),
))


class Model:
    """Static description of a scene on one device (see module docstring).

    Made by ModelBuilder.finalize, which decides everything (grid, cell capacity, bonds, time
    step estimate). Host tables (numpy) are declared in TABLES and kept as ``<name>_np``;
    device arrays are declared in FIELDS. ``data`` holds the structs the kernels take.
    """

    FIELDS = FIELDS
    TABLES = TABLES

    @classmethod
    def batch(cls, models) -> "Model":
        """One Model of several finalized single models, as worlds 0, 1, ... (gouge_warp/batch.py)."""
        from .batch import batch_models  # (batch.py imports this module)

        return batch_models(models)

    @classmethod
    def _build(cls, b: ModelBuilder, law: ContactLaw, device: str, precision: str, opt: ContactOptions) -> "Model":
        m = cls()
        T = types_for(precision)
        m.device, m.precision, m.law, m.options = device, precision, law, opt
        m.gravity = b.gravity
        m.periodic = b.periodic_x is not None
        m.period_x0, m.period = (b.periodic_x if m.periodic else (0.0, 1.0))
        m.body_names = [s.name for s in b.bodies]
        m.n_bodies = len(b.bodies)
        kin = np.array([s.kinematic for s in b.bodies], dtype=np.int32)
        m.body_kinematic_np = kin
        m.body_motion = [s.motion for s in b.bodies]
        m.body_grain_np = np.array([s.grain for s in b.bodies], dtype=np.int32)
        m.n_dynamic = int((kin == 0).sum())
        m.input_vertices_np = np.concatenate([np.asarray(s.vertices, np.float64) for s in b.bodies]).reshape(-1, 2)
        m.input_vertex_start_np = np.concatenate([[0], np.cumsum([len(s.vertices) for s in b.bodies])]).astype(np.int64)

        # mass properties and body-frame contours, the polygons of one vertex count at a time
        # (the same arithmetic as one by one: a million-body model builds in seconds)
        mass = np.zeros(m.n_bodies)
        inertia = np.zeros(m.n_bodies)
        area = np.zeros(m.n_bodies)
        q0 = np.zeros((m.n_bodies, 3))
        qd0 = np.array([s.velocity for s in b.bodies], dtype=np.float64).reshape(-1, 3)
        radius = np.zeros(m.n_bodies)
        perimeter = np.zeros(m.n_bodies)
        density = np.array([s.density for s in b.bodies], dtype=np.float64)
        n_vertices = np.diff(m.input_vertex_start_np)
        groups = [(nv, np.flatnonzero(n_vertices == nv)) for nv in np.unique(n_vertices)]
        dyn_seg = []  # (only their median is used: any order)
        for nv, ks in groups:
            verts = m.input_vertices_np[m.input_vertex_start_np[ks][:, None] + np.arange(nv)]
            a, c, j = polygon_properties_batch(verts)
            area[ks], mass[ks], inertia[ks] = a, density[ks] * a, density[ks] * j
            q0[ks, :2] = c
            local = verts - c[:, None, :]
            radius[ks] = np.hypot(local[..., 0], local[..., 1]).max(axis=1)
            e = np.roll(local, -1, axis=1) - local
            seg = np.hypot(e[..., 0], e[..., 1])
            perimeter[ks] = seg.sum(axis=1)
            dyn_seg.append(seg[kin[ks] == 0].ravel())
        m.body_area_np, m.body_mass_np, m.body_inertia_np = area, mass, inertia
        m.body_radius_np, m.body_perimeter_np = radius, perimeter
        m.q0_np, m.qd0_np = q0, qd0
        seg_all = np.concatenate(dyn_seg)
        if not len(seg_all):  # walls only
            seg_all = np.concatenate([np.hypot(*(np.roll(s.vertices, -1, 0) - s.vertices).T) for s in b.bodies])
        m.median_segment = float(np.median(seg_all))
        dyn_size = np.sqrt(area[kin == 0]) if m.n_dynamic else np.sqrt(area)
        m.median_size = float(np.median(dyn_size))
        m.min_size = float(dyn_size.min())

        if m.periodic:
            for k, s in enumerate(b.bodies):
                if not s.kinematic and 2.0 * radius[k] > 0.5 * m.period:
                    raise GeometryError(
                        f"{s.name}: a free body {2 * radius[k]:.3g} m across is larger than half the period "
                        f"({m.period:.3g} m); minimum-image contacts need bodies smaller than period/2")

        # contour nodes (vertices plus optional edge nodes)
        wall_spacing = opt.wall_node_spacing or m.median_segment
        # a body with evenly spaced nodes or open edges is subdivided alone; the others (nodes at
        # the vertices) a vertex count at a time, by _subdivide's arithmetic
        spacing = [wall_spacing if s.kinematic else opt.node_spacing for s in b.bodies]
        alone = [k for k, s in enumerate(b.bodies) if spacing[k] or s.open_edges]
        own = {}
        for k in alone:
            s = b.bodies[k]
            pts, edge_of = _subdivide(s.vertices - q0[k, :2], spacing[k])
            own[k] = (pts, np.array([0 if e in s.open_edges else 1 for e in edge_of], dtype=np.int32))
        n_body_nodes = n_vertices.copy()
        for k, (pts, _) in own.items():
            n_body_nodes[k] = len(pts)
        starts = np.concatenate([[0], np.cumsum(n_body_nodes)])
        node_local = np.zeros((int(starts[-1]), 2))
        m.seg_active_np = np.ones(len(node_local), dtype=np.int32)
        is_alone = np.zeros(m.n_bodies, dtype=bool)
        is_alone[alone] = True
        for nv, ks in groups:
            ks = ks[~is_alone[ks]]
            local = m.input_vertices_np[m.input_vertex_start_np[ks][:, None] + np.arange(nv)] - q0[ks, None, :2]
            node_local[starts[ks][:, None] + np.arange(nv)] = local + (np.roll(local, -1, axis=1) - local) * (0 / 1)
        for k, (pts, active) in own.items():
            node_local[starts[k]:starts[k + 1]] = pts
            m.seg_active_np[starts[k]:starts[k + 1]] = active
        m.node_body_np = np.repeat(np.arange(m.n_bodies, dtype=np.int32), n_body_nodes)
        m.body_node_start_np = starts.astype(np.int32)
        m.n_nodes = len(node_local)
        idx = np.arange(m.n_nodes)
        start_of = m.body_node_start_np[m.node_body_np]
        count_of = np.diff(m.body_node_start_np)[m.node_body_np]
        m.node_next_np = (start_of + (idx - start_of + 1) % count_of).astype(np.int32)
        m.node_prev_np = (start_of + (idx - start_of - 1) % count_of).astype(np.int32)
        m.node_local_np = node_local
        e = node_local[m.node_next_np] - node_local
        seg_len = np.hypot(e[:, 0], e[:, 1]) * m.seg_active_np
        m.seg_length_np = seg_len
        seg_n = np.stack([e[:, 1], -e[:, 0]], axis=1) / np.maximum(np.hypot(e[:, 0], e[:, 1]), 1e-300)[:, None]
        seg_n *= m.seg_active_np[:, None]
        vn = seg_n + seg_n[m.node_prev_np]
        norm = np.hypot(vn[:, 0], vn[:, 1])
        m.node_normal_local_np = vn / np.maximum(norm, 1e-300)[:, None]

        # detection distances
        m.contact_margin = opt.contact_margin or 0.02 * m.median_segment
        m.skin = opt.skin or 0.1 * m.median_segment
        # Bonded contacts are followed up to their largest opening; an opening larger than a
        # quarter segment (absurdly strong or soft bonds) is capped, and such a bond breaks as
        # "lost" when its node leaves the detection range.
        opening = min(1.05 * (law.gap_ini + law.bond_opening), 0.25 * m.median_segment) if law.bonded else 0.0
        m.detection = m.contact_margin + opening
        # Overlaps stay near 1 % of a subgrain in a packing, but reach 10-15 % under point loads
        # (a platen on the pole vertex of a disc at sigma_eq ~ 170 MPa). An overlap beyond overlap_limit stops the run (the next steps
        # could tunnel); candidates deeper than penetration_limit are not contacts at all (a
        # far-side segment must never be taken for the near one). The grid covers overlap_limit.
        m.overlap_limit = opt.overlap_fraction * m.median_size
        m.penetration_limit = 1.5 * m.overlap_limit
        # a contact that did not exist last step must start shallower than this
        m.new_contact_limit = max(m.detection, 0.05 * m.median_size)
        m.inflate = max(m.detection, m.overlap_limit) + m.skin
        m.runaway_step = 0.1 * m.median_size
        m.slots = int(opt.slots_per_node)
        m.corner_wedge = bool(opt.corner_wedge)
        m.node_list_capacity = int(opt.node_list_capacity)

        # grid layout
        # A node reads only its own cell, so any cell size is correct. The candidates of a node
        # are the segments whose inflated boxes cover its cell: ~ (segment + 2 inflate + h)^2 of
        # segment density; small cells keep that near its floor, at the price of more cells per
        # segment at (rare) rebuilds.
        h = max(0.5 * m.median_segment, m.inflate)
        if b.domain is not None:
            x0, y0, x1, y1 = b.domain
        else:
            allv = np.concatenate([s.vertices for s in b.bodies])
            x0, y0 = allv.min(axis=0)
            x1, y1 = allv.max(axis=0)
            pad = 0.05 * max(x1 - x0, y1 - y0)
            x0, y0, x1, y1 = x0 - pad, y0 - pad, x1 + pad, y1 + pad
        if m.periodic:
            nx = max(1, int(m.period // h))
            h = m.period / nx
            x0 = m.period_x0
        else:
            nx = max(1, int(math.ceil((x1 - x0) / h)))
        ny = max(1, int(math.ceil((y1 - y0) / h)))
        if nx * ny > 50_000_000:
            raise ValueError(f"the broadphase grid would have {nx * ny} cells: the domain is too large for the "
                             f"cell size {h:.3g} m (set a tighter domain with ModelBuilder.set_domain)")
        m.grid_origin = (float(x0), float(y0))
        m.cell_size, m.nx, m.ny = float(h), int(nx), int(ny)
        m.n_cells = m.nx * m.ny

        # Critical time step. Each body sees at most twice its perimeter of contact (two passes):
        # K = 2 k_max P, omega = max(sqrt(K / m), sqrt(K R^2 / I)). Symplectic Euler with viscous
        # damping is stable for omega dt < 2 (sqrt(1 + zeta^2) - zeta); the per-contact damping of
        # N parallel node contacts adds up to zeta <= gamma sqrt(N), N = 2 x the body's nodes. A
        # further 0.85 is the margin measured on a bonded disc (bonds broke spontaneously at
        # 1.15 x this estimate, never below it).
        k_tot = 2.0 * law.k_max * perimeter
        dyn = kin == 0
        if m.n_dynamic:
            omega = np.maximum(np.sqrt(k_tot[dyn] / mass[dyn]), np.sqrt(k_tot[dyn] * radius[dyn] ** 2 / inertia[dyn]))
            n_nodes_body = np.diff(m.body_node_start_np)[dyn]
            zeta = law.gamma * np.sqrt(2.0 * n_nodes_body)
            per_body = 0.85 * 2.0 * (np.sqrt(1.0 + zeta**2) - zeta) / omega
            j = int(np.argmin(per_body))
            m.dt_critical = float(per_body[j])
            m.dt_critical_body = int(np.flatnonzero(dyn)[j])
        else:
            m.dt_critical, m.dt_critical_body = math.inf, -1

        m.bond_pairs_np = np.array(sorted(set(b.bond_pairs)), dtype=np.int64).reshape(-1, 2)
        m._upload(T)
        m._make_bonds()
        return m

    # -- device arrays ----------------------------------------------------------------------
    def _upload(self, T) -> None:
        self.types = T
        inv_m = np.where(self.body_kinematic_np == 0, 1.0 / np.maximum(self.body_mass_np, 1e-300), 0.0)
        inv_i = np.where(self.body_kinematic_np == 0, 1.0 / np.maximum(self.body_inertia_np, 1e-300), 0.0)
        self._put("body_inv_mass", inv_m)
        self._put("body_inv_inertia", inv_i)
        for name in ("body_kinematic", "body_radius", "node_body", "node_next", "node_prev", "node_local",
                     "node_normal_local", "seg_active", "seg_length"):
            self._put(name, getattr(self, name + "_np"))
        self._put("body_node_first", self.body_node_start_np[:-1])
        self._put("body_node_count", np.diff(self.body_node_start_np))
        self._put("body_q0", self.q0_np)
        self._put("body_qd0", self.qd0_np)
        self.n_worlds = 1
        self._put("body_world", np.zeros(self.n_bodies, dtype=np.int32))
        self._put("cell_world", np.zeros(self.n_cells, dtype=np.int32))
        self.world_structs = [self._own_world_structs()]
        self._make_data()
        S = structs_for(self.precision)
        # the node frames at the initial poses, by the kernel a step uses (bit for bit the same)
        self._put("node_offset0", np.zeros((self.n_nodes, 2)))
        self._put("node_normal0", np.zeros((self.n_nodes, 2)))
        node_frames(self, self.body_q0, fill(S.NodeFrames(), offset=self.node_offset0, normal=self.node_normal0))

    def _own_world_structs(self) -> dict:
        """This model's constants as the per-world structs the kernels index by world: the
        detection distances, the law, the integration's constants and the grid layout."""
        S, T = structs_for(self.precision), self.types
        scalar = T.scalar
        Grid, GridLayout = grid_struct(self.precision)
        constants = self.law.kernel_constants()
        return dict(
            detection=fill(detection_struct(self.precision)(), detection=scalar(self.detection),
                           penetration_limit=scalar(self.penetration_limit),
                           new_contact_limit=scalar(self.new_contact_limit), tie_eps=scalar(TIE_EPS),
                           period=scalar(self.period)),
            law=fill(law_struct(self.precision)(),
                     **{k: scalar(constants[k]) for k in ("k_n", "k_t", "mu", "gamma", "k_bond", "t_pass", "c_pass")},
                     overlap_limit=scalar(self.overlap_limit)),
            motion=fill(control_structs(self.precision)[1](), gravity=T.vec2(*self.gravity),
                        period_x0=scalar(self.period_x0), period=scalar(self.period),
                        runaway_step=scalar(self.runaway_step)),
            layout=fill(GridLayout(), origin=T.vec2(*self.grid_origin), inv_cell=scalar(1.0 / self.cell_size),
                        nx=self.nx, ny=self.ny, cell_base=0, inflate=scalar(self.inflate),
                        half_skin=scalar(0.5 * self.skin), period=scalar(self.period)),
        )

    def _make_data(self) -> None:
        """``data``: the structs the kernels take (the per-world ones as arrays, one element per
        world)."""
        S = structs_for(self.precision)
        Grid, GridLayout = grid_struct(self.precision)
        ws = self.world_structs
        dev = self.device
        self.grid_layout = wp.array([w["layout"] for w in ws], dtype=GridLayout, device=dev)
        self.data = SimpleNamespace(
            contour=fill(S.Contour(), node_body=self.node_body, node_prev=self.node_prev, node_next=self.node_next,
                         node_local=self.node_local, node_normal_local=self.node_normal_local,
                         seg_active=self.seg_active, seg_length=self.seg_length,
                         body_node_first=self.body_node_first, body_node_count=self.body_node_count),
            bodies=fill(S.Bodies(), inv_mass=self.body_inv_mass, inv_inertia=self.body_inv_inertia,
                        kinematic=self.body_kinematic, radius=self.body_radius, world=self.body_world),
            detections=wp.array([w["detection"] for w in ws], dtype=detection_struct(self.precision), device=dev),
            laws=wp.array([w["law"] for w in ws], dtype=law_struct(self.precision), device=dev),
            motions=wp.array([w["motion"] for w in ws], dtype=control_structs(self.precision)[1], device=dev),
        )

    def _put(self, name: str, values) -> None:
        """Upload host values as the declared device field ``name``."""
        f = next(f for f in FIELDS if f.name == name)
        setattr(self, name, wp.array(values, dtype=warp_dtype(self.types, f.dtype), device=self.device))

    def _make_bonds(self) -> None:
        """Size the grid cells and turn declared bond pairs into intact node contacts.

        A bond is one node contact (node of A on a segment of B) between a declared pair whose
        gap at the start is within gap_ini; its reference gap is that initial gap.
        """
        none_i, none_f = np.zeros(0, np.int32), np.zeros(0)
        self._set_bonds(none_i, none_i, none_f, none_i, none_f, none_f)
        self._initial_slots()  # (the detection's scratch State clones them)
        self.bonds_missing = np.zeros((0, 2), dtype=np.int64)
        cand = detect_contacts(self)  # also fixes cell_capacity
        if len(self.bond_pairs_np) and not self.law.bonded:
            raise ValueError("bond pairs were declared but the contact law has no bonds (give k_bond, t_bond, c_bond)")
        if len(self.bond_pairs_np):
            partner, gap = cand["partner"], cand["gap"]
            node = np.repeat(np.arange(self.n_nodes), self.slots)
            a = self.node_body_np[node]
            key = np.minimum(a, partner).astype(np.int64) * self.n_bodies + np.maximum(a, partner)
            pair_key = self.bond_pairs_np[:, 0] * self.n_bodies + self.bond_pairs_np[:, 1]
            sel = np.flatnonzero((partner >= 0) & _member(key, pair_key) & (np.abs(gap) <= self.law.gap_ini))
            # The bond table in a canonical order, by node then partner: a node's slots are in the
            # order its cell lists them, which on CUDA depends on the atomics of the grid build,
            # and a resume rebuilds the model and checks the table against the checkpoint's. (On
            # the CPU the cell order is by segment id, so by partner: this changes nothing there.)
            sel = sel[np.lexsort((partner[sel], node[sel]))]
            bond_node, bond_partner = node[sel].astype(np.int32), partner[sel].astype(np.int32)
            lc, wedge = self._bond_contact_lengths(bond_node, bond_partner, node, partner, gap)
            self._set_bonds(bond_node, bond_partner, gap[sel].astype(np.float64),
                            cand["segment"][sel].astype(np.int32), lc, cand["xi"][sel].astype(np.float64), wedge)
            self.bonds_missing = self.bond_pairs_np[~_member(pair_key, key[sel])]
        self._initial_slots()

    def _initial_slots(self) -> None:
        """The initial contact slots a State clones: intact bonds pre-filled, in the order of
        the bond table."""
        partner = np.full(self.n_slots, -1, dtype=np.int32)
        bond = np.full(self.n_slots, -1, dtype=np.int32)
        if self.n_bonds:
            # k_of: how many bonds of the same node come before this one in the table
            order = np.argsort(self.bond_node_np, kind="stable")
            node_sorted = self.bond_node_np[order]
            first = np.searchsorted(node_sorted, node_sorted, side="left")
            k_of = np.empty(len(order), dtype=np.int64)
            k_of[order] = np.arange(len(order)) - first
            sl = self.bond_node_np.astype(np.int64) * self.slots + k_of
            partner[sl] = self.bond_partner_np
            bond[sl] = np.arange(self.n_bonds, dtype=np.int32)
        self._put("slot_partner0", partner)
        self._put("slot_bond0", bond)
        self._put("bond_intact0", np.ones(self.count("n_bond_rows"), dtype=np.int32) * (self.n_bonds > 0))

    def _bond_contact_lengths(self, bond_node, bond_partner, cand_node, cand_partner, cand_gap):
        """Contact length L_c (m) of each bond, fixed when the bond is made, and the half it
        leaves out (1 previous, 2 next, 0 none; kernels/contact_law.py: the wedge of a broken
        bond).

        The halves of the node's two segments that face the partner at t = 0: a neighbour node
        bonded to, or overlapping, the same partner marks its segment as facing. With one facing
        neighbour only that half counts; with none or both, both halves. So a vertex where
        three subgrains meet splits its length between its two faces, and the bonds of a face
        add up to the face's length per pass (its strength stays T_bond L and C_bond L). Fixed
        once, the length cannot switch with a neighbour's state during the run, which keeps the
        bonded force derivable from a potential.
        """
        # (node, partner) pairs as one int64 key each: a set lookup per bond, vectorised
        key = lambda node, partner: node.astype(np.int64) * self.n_bodies + partner  # noqa: E731
        over = (cand_partner >= 0) & (cand_gap < 0)
        touching = np.concatenate([key(bond_node, bond_partner), key(cand_node[over], cand_partner[over])])
        prev, nxt = self.node_prev_np[bond_node], self.node_next_np[bond_node]
        f_prev = _member(key(prev, bond_partner), touching).astype(np.float64)
        f_next = _member(key(nxt, bond_partner), touching).astype(np.float64)
        len_prev, len_next = self.seg_length_np[prev], self.seg_length_np[bond_node]
        one_side = (f_prev + f_next) == 1
        lc = np.where(one_side, 0.5 * (f_prev * len_prev + f_next * len_next), 0.5 * (len_prev + len_next))
        return lc, np.where(one_side, 1 + f_prev, 0).astype(np.int32)

    def _set_bonds(self, bond_node, bond_partner, gap0, segment, lc, xi0, wedge=None) -> None:
        self.bond_node_np, self.bond_partner_np, self.bond_gap0_np = bond_node, bond_partner, gap0
        self.bond_segment_np, self.bond_lc_np, self.bond_xi0_np = segment, lc, xi0
        self.bond_wedge_np = np.zeros(len(bond_node), np.int32) if wedge is None else wedge
        self.n_bonds = len(bond_node)
        self.bond_body_a_np = self.node_body_np[bond_node]
        self.bond_body_b_np = bond_partner
        one = self.n_bonds == 0
        self._put("bond_gap0", np.zeros(1) if one else gap0)
        self._put("bond_segment", np.zeros(1, np.int32) if one else segment)
        self._put("bond_lc", np.zeros(1) if one else lc)
        self._put("bond_xi0", np.zeros(1) if one else xi0)
        self._put("bond_wedge", np.zeros(1, np.int32) if one else self.bond_wedge_np)
        self.body_initial_bonds_np = np.bincount(self.bond_body_a_np, minlength=self.n_bodies) + np.bincount(
            self.bond_body_b_np, minlength=self.n_bodies)

    # -- counts the declared fields are sized by ------------------------------------------------
    @property
    def n_slots(self) -> int:
        return self.n_nodes * self.slots

    def count(self, length: str) -> int:
        """The number of rows of a declared field's ``length`` (see declared.Field)."""
        if length == "n_bond_rows":
            return max(self.n_bonds, 1)
        if length == "n_cell_items":
            return self.n_cells * self.cell_capacity  # (decided by the detection at finalize)
        if length == "n_node_items":
            return self.n_nodes * max(self.node_list_capacity, 1)  # (one placeholder row without lists)
        return dict(n_bodies=self.n_bodies, n_nodes=self.n_nodes, n_slots=self.n_slots, n_cells=self.n_cells,
                    status_size=STATUS_SIZE, one=1, n_worlds=self.n_worlds)[length]

    def table(self, name: str) -> np.ndarray:
        return getattr(self, name + "_np")

    # -- conveniences -----------------------------------------------------------------------
    @property
    def bonded(self) -> bool:
        return self.n_bonds > 0

    @property
    def n_bond_pairs(self) -> int:
        return len(self.bond_pairs_np)

    def body_vertices_world(self, q: np.ndarray) -> list[np.ndarray]:
        """Contour nodes of every body in world coordinates for poses q (n_bodies, 3)."""
        start = self.body_node_start_np
        return [local_to_world(self.node_local_np[start[k]:start[k + 1]], q[k]) for k in range(self.n_bodies)]

    def bodies_outside_grid(self, q: np.ndarray) -> np.ndarray:
        """Dynamic bodies whose centre (poses q, (n_bodies, 3), m) lies outside the broadphase
        grid's extent (along x only where the domain is not periodic). Such bodies still collide
        correctly, but they crowd the edge cells they are clamped to: the usual cause of a cell
        overflow late in a run (fragments flying off)."""
        x0, y0 = self.grid_origin
        x, y = q[:, 0], q[:, 1]
        out = (y < y0) | (y > y0 + self.ny * self.cell_size)
        if not self.periodic:
            out |= (x < x0) | (x > x0 + self.nx * self.cell_size)
        return np.flatnonzero(out & (self.body_kinematic_np == 0))

    def state(self):
        """A fresh State at the builder's initial poses and velocities (clones; no kernel runs)."""
        return State(self)

    def control(self):
        """Wall drives at the builder's imposed velocities, no servo."""
        return Control(self)

    def summary(self) -> dict:
        return dict(
            n_bodies=self.n_bodies, n_dynamic=self.n_dynamic, n_nodes=self.n_nodes, n_bonds=self.n_bonds,
            n_bond_pairs=self.n_bond_pairs, precision=self.precision, device=self.device,
            periodic=self.periodic, grid=(self.nx, self.ny), cell_size=self.cell_size,
            dt_critical=self.dt_critical, detection=self.detection, skin=self.skin,
            # declared bond pairs that found no contact within gap_ini at the start (not bonded)
            n_bond_pairs_missing=len(self.bonds_missing),
        )
