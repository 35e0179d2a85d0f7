r"""
Collision shapes: boxes, spheres, cylinders and triangle meshes, with their bounding spheres.

Every shape is centred on its own frame, as in URDF ``<collision>`` and in
visualization_msgs markers: a box of ``size`` (x, y, z) spans :math:`\pm size/2`, a cylinder
of ``radius`` and ``length`` has its axis along z and spans :math:`\pm length/2`; a mesh keeps
the vertex coordinates of its file (times ``scale``).

The bounding sphere (centre in the shape frame, radius) is what the scene's broad phase
compares; the exact distance of two shapes is ``python-fcl``'s (GJK, or a BVH for meshes).
Meshes are read with ``trimesh``, an optional dependency: without it a mesh is rejected with
a message saying so.
"""

import hashlib
import math
import os

import numpy as np

from ..core import finite_array, InvalidInputError

SHAPE_KINDS = ('box', 'sphere', 'cylinder', 'mesh')
# The largest size, and the largest |coordinate| of a mesh vertex, obstacle position or
# padding, m: far beyond any robot's workspace, and small enough that the squared distances
# of the checks stay finite (beyond ~1e154 m they overflow to inf).
MAX_EXTENT = 1e6


def require_fcl():
    """
    Return the ``fcl`` module (python-fcl).

    Raise InvalidInputError naming the package if it is missing.
    """
    try:
        import fcl
    except ImportError as error:
        raise InvalidInputError(
            f'collision checking needs python-fcl (pip install python-fcl): {error}'
        ) from None
    return fcl


class Shape:
    """
    One collision shape.

    :param kind: "box", "sphere", "cylinder" or "mesh".
    :param dimensions: box (x, y, z) edge lengths; sphere (radius,); cylinder
        (radius, length); mesh () — all in m, each > 0.
    :param vertices: mesh only, (V, 3) in m.
    :param triangles: mesh only, (F, 3) vertex indices.
    :param source: where the mesh came from (messages only).
    """

    __slots__ = ('kind', 'dimensions', 'vertices', 'triangles', 'source', '_digest')

    def __init__(self, kind, dimensions=(), vertices=None, triangles=None, source=''):
        self.kind = kind
        self.dimensions = tuple(float(x) for x in dimensions)
        self.vertices = None if vertices is None else np.asarray(vertices, dtype=float)
        self.triangles = None if triangles is None else np.asarray(triangles, dtype=np.int64)
        self.source = source
        self._digest = None

    def __getstate__(self):
        return (self.kind, self.dimensions, self.vertices, self.triangles, self.source)

    def __setstate__(self, state):
        self.kind, self.dimensions, self.vertices, self.triangles, self.source = state
        self._digest = None

    def __repr__(self):
        if self.kind == 'mesh':
            return f'Shape(mesh, {len(self.triangles)} triangles from {self.source!r})'
        return f'Shape({self.kind}, {self.dimensions})'

    @property
    def digest(self):
        """Bytes that identify the shape's geometry (cache keys of the collision engine)."""
        if self._digest is None:
            h = hashlib.sha1(self.kind.encode())
            h.update(np.asarray(self.dimensions, dtype=float).tobytes())
            if self.kind == 'mesh':
                h.update(self.vertices.tobytes())
                h.update(self.triangles.tobytes())
            self._digest = h.digest()
        return self._digest

    def bounding_sphere(self):
        """``(centre (3,), radius)`` of a sphere that contains the shape, in its frame."""
        if self.kind == 'box':
            return np.zeros(3), 0.5 * float(norm(self.dimensions))
        if self.kind == 'sphere':
            return np.zeros(3), self.dimensions[0]
        if self.kind == 'cylinder':
            radius, length = self.dimensions
            return np.zeros(3), float(np.hypot(radius, 0.5 * length))
        centre = 0.5 * (self.vertices.min(axis=0) + self.vertices.max(axis=0))
        return centre, float(norm(self.vertices - centre).max())

    def covering_spheres(self, max_spheres=8):
        r"""
        Return spheres ``(centres (S, 3), radii (S,))`` whose union contains the shape.

        The spheres are in the shape's frame: a box or cylinder longer than it is wide is cut
        along its longest axis into :math:`S` equal cells, each covered by the sphere through
        its corners,

        .. math:: \rho = \sqrt{\rho_\perp^2 + (L / 2S)^2}, \qquad
                  S = \min(\lceil L / 2\rho_\perp \rceil, S_{max}),

        with :math:`\rho_\perp` the half-diagonal of the cross-section (a cylinder's
        radius). Tighter than one bounding sphere for the long links of an arm. A sphere (and
        a mesh: its bounding sphere) is one sphere.
        """
        if self.kind in ('box', 'cylinder'):
            if self.kind == 'box':
                dims = np.asarray(self.dimensions)
                axis = int(np.argmax(dims))
                length = dims[axis]
                cross = 0.5 * float(np.linalg.norm(np.delete(dims, axis)))
            else:
                axis, (cross, length) = 2, self.dimensions
            count = int(min(max(1, math.ceil(length / (2.0 * cross))), max_spheres))
            offsets = (np.arange(count) + 0.5) / count * length - 0.5 * length
            centres = np.zeros((count, 3))
            centres[:, axis] = offsets
            return centres, np.full(count, math.hypot(cross, 0.5 * length / count))
        centre, radius = self.bounding_sphere()
        return centre[None], np.array([radius])

    def distance_bound(self, points):
        """
        Return a (...,) lower bound of the distance from ``points`` (..., 3) to the shape.

        ``points`` are in the shape's frame. The bound is exact for a box, a sphere and a
        cylinder (0 inside); for a mesh it is the distance to its axis-aligned bounding box.
        """
        if self.kind == 'sphere':
            return np.maximum(np.linalg.norm(points, axis=-1) - self.dimensions[0], 0.0)
        if self.kind == 'cylinder':
            radius, length = self.dimensions
            radial = np.maximum(np.hypot(points[..., 0], points[..., 1]) - radius, 0.0)
            axial = np.maximum(np.abs(points[..., 2]) - 0.5 * length, 0.0)
            return np.hypot(radial, axial)
        if self.kind == 'box':
            centre, half = np.zeros(3), 0.5 * np.asarray(self.dimensions)
        else:
            low, high = self.vertices.min(axis=0), self.vertices.max(axis=0)
            centre, half = 0.5 * (low + high), 0.5 * (high - low)
        outside = np.maximum(np.abs(points - centre) - half, 0.0)
        return np.linalg.norm(outside, axis=-1)

    def fcl_geometry(self):
        """Return the python-fcl geometry of the shape (a BVH model for a mesh)."""
        fcl = require_fcl()
        if self.kind == 'box':
            return fcl.Box(*self.dimensions)
        if self.kind == 'sphere':
            return fcl.Sphere(self.dimensions[0])
        if self.kind == 'cylinder':
            return fcl.Cylinder(*self.dimensions)
        model = fcl.BVHModel()
        model.beginModel(len(self.vertices), len(self.triangles))
        model.addSubModel(self.vertices, self.triangles)
        model.endModel()
        return model


def norm(vectors):
    """
    Return the Euclidean norms of ``vectors`` (..., 3) without overflow.

    ``np.linalg.norm`` squares the components: beyond ~1e154 its result is inf. Here each
    vector is first divided by its largest |component|. For one-off sizes, not the checks'
    inner loops: there every coordinate is within :data:`MAX_EXTENT` of the base.
    """
    vectors = np.asarray(vectors, dtype=float)
    scale = np.abs(vectors).max(axis=-1, keepdims=True)
    unit = np.divide(vectors, scale, out=np.zeros_like(vectors), where=scale > 0)
    return scale[..., 0] * np.sqrt(np.einsum('...i,...i->...', unit, unit))


def within_extent(values, field, what='coordinate'):
    """
    Return ``values`` (a float array); raise InvalidInputError if one exceeds MAX_EXTENT.

    The message names ``field``, the index, the value and the bound, e.g.
    ``scene.obstacles[1].position[0] is 1e+200: every coordinate must be within +-1e+06 m``.
    """
    array = np.asarray(values, dtype=float)
    beyond = ~(np.abs(array) <= MAX_EXTENT)
    if beyond.any():
        index = np.unravel_index(int(np.argmax(beyond)), array.shape) if array.ndim else ()
        where = ''.join(f'[{k}]' for k in index)
        raise InvalidInputError(
            f'{field}{where} is {float(array[index]):g}: every {what} must be within '
            f'+-{MAX_EXTENT:g} m')
    return array


def _positive(values, field, count):
    array = finite_array(values, field)
    if array.ndim == 0:
        array = array.reshape(1)
    if array.shape != (count,):
        raise InvalidInputError(f'{field} has {array.size} values: expected {count}')
    if (array <= 0).any():
        k = int(np.argmax(array <= 0))
        raise InvalidInputError(f'{field}[{k}] is {array[k]}: must be > 0 (m)')
    if (array > MAX_EXTENT).any():
        k = int(np.argmax(array > MAX_EXTENT))
        raise InvalidInputError(
            f'{field}[{k}] is {array[k]:g}: must be at most {MAX_EXTENT:g} m')
    return array


def box(size, field='size'):
    """Return a box of edge lengths ``size`` (x, y, z), m."""
    return Shape('box', _positive(size, field, 3))


def sphere(radius, field='radius'):
    """Return a sphere of ``radius``, m."""
    return Shape('sphere', _positive(radius, field, 1))


def cylinder(radius, length, field='cylinder'):
    """Return a cylinder of ``radius`` and ``length`` (along z), m."""
    return Shape('cylinder', (_positive(radius, f'{field}.radius', 1)[0],
                              _positive(length, f'{field}.length', 1)[0]))


def mesh(vertices, triangles, source='', field='mesh'):
    """Return a triangle mesh: ``vertices`` (V, 3) m and ``triangles`` (F, 3) indices."""
    vertices = finite_array(vertices, f'{field}.vertices', shape=(None, 3))
    beyond = ~(np.abs(vertices) <= MAX_EXTENT).all(axis=1)
    if beyond.any():
        k = int(np.argmax(beyond))
        raise InvalidInputError(
            f"{field} ({source or 'inline'}) has vertex {k} at {vertices[k].tolist()} m: "
            f'every vertex coordinate must be within +-{MAX_EXTENT:g} m (is the scale right?)')
    triangles = np.asarray(triangles)
    if triangles.ndim != 2 or triangles.shape[1] != 3 or len(triangles) == 0:
        raise InvalidInputError(
            f"{field} ({source or 'inline'}) has triangles of shape {triangles.shape}: "
            'expected (F, 3) with F >= 1')
    if triangles.min() < 0 or triangles.max() >= len(vertices):
        raise InvalidInputError(
            f"{field} ({source or 'inline'}) has a triangle index outside 0..{len(vertices) - 1}")
    return Shape('mesh', (), vertices, triangles.astype(np.int64), source)


def mesh_from_file(path, scale=(1.0, 1.0, 1.0), field='mesh', scale_field=None):
    """
    Return a mesh read by ``trimesh`` from ``path`` (STL, OBJ, PLY, ...), scaled per axis.

    Messages name the file as ``field`` and the scale as ``scale_field`` (default
    ``<field>.scale``).
    """
    try:
        import trimesh
    except ImportError:
        raise InvalidInputError(
            f"{field} '{path}' needs the trimesh package to load meshes (pip install trimesh)"
        ) from None
    if not os.path.isfile(path):
        raise InvalidInputError(f"{field} file '{path}' does not exist")
    try:
        loaded = trimesh.load(path, force='mesh')
    except Exception as error:  # trimesh raises many kinds for unreadable files
        raise InvalidInputError(f"{field} file '{path}' cannot be read: {error}") from None
    if len(getattr(loaded, 'faces', ())) == 0:
        raise InvalidInputError(f"{field} file '{path}' holds no triangles")
    if np.ndim(scale) == 0:
        scale = [scale] * 3
    factors = _positive(scale, scale_field or f'{field}.scale', 3)
    return mesh(np.asarray(loaded.vertices) * factors, np.asarray(loaded.faces), path, field)
