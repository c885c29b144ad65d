"""The support polygon and the stability margins a ZMP controller's users need.

* ``SupportPolygon``: the convex hull of the ground contacts in base_link (x forward, z up,
  origin on the ground in the middle of the wheel axle), counter-clockwise seen from above.
  From the URDF: a wheel touches the ground under its axle, a caster under the centre of its
  collision sphere (the ground is z = 0).
* ``edge_distances(point)``: signed distance [m] of a ground point to each edge's line,
  positive inside; ``margin(point)``: the smallest one and its edge (the least-stable edge).
  Edge i runs from vertex i to vertex i + 1.
* ``force_angle(...)``: the force-angle stability measure of Papadopoulos and Rey (ICRA 1996),
  per edge; beta < 0 on an edge: tipping about it (definition: docs/zmp.md, "Force-angle").
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .model import parse_urdf

WHEEL_LINKS = ('left_wheel_link', 'right_wheel_link')
CASTER_LINKS = ('caster_1_link', 'caster_2_link')
SUPPORT_LINKS = WHEEL_LINKS + CASTER_LINKS
BASE_LINK = 'base_link'


@dataclass(frozen=True)
class SupportPolygon:
    """Convex, counter-clockwise vertices (n, 2) [m] in base_link and the links they come from."""
    vertices: np.ndarray
    names: tuple
    _p0: np.ndarray = field(init=False, repr=False, compare=False)    # edge start points
    _dir: np.ndarray = field(init=False, repr=False, compare=False)   # unit edge directions

    def __post_init__(self):
        v = np.asarray(self.vertices, float)
        if v.ndim != 2 or v.shape[1] != 2 or len(v) < 3 or not np.all(np.isfinite(v)):
            raise ValueError(f'support polygon needs >= 3 finite (x, y) vertices, got {v.shape}')
        if _signed_area(v) <= 0:
            raise ValueError('support polygon vertices must be counter-clockwise and not '
                             'degenerate')
        object.__setattr__(self, 'vertices', v)
        edges = np.roll(v, -1, axis=0) - v
        lengths = np.linalg.norm(edges, axis=1)
        object.__setattr__(self, '_p0', v)
        object.__setattr__(self, '_dir', edges / lengths[:, None])

    @property
    def edge_names(self) -> tuple:
        n = len(self.names)
        return tuple(f'{self.names[i]}--{self.names[(i + 1) % n]}' for i in range(n))

    def edge_distances(self, point) -> np.ndarray:
        """Signed distance [m] of the ground point (x, y[, z]) to each edge line; > 0 inside."""
        d = np.asarray(point, float)[:2] - self._p0
        return self._dir[:, 0] * d[:, 1] - self._dir[:, 1] * d[:, 0]

    def edge_distances_many(self, points) -> np.ndarray:
        """(n, edges) signed distances [m] of n ground points (n, 2) to each edge line."""
        d = np.asarray(points, float)[:, None, :2] - self._p0[None, :, :]
        return self._dir[None, :, 0] * d[..., 1] - self._dir[None, :, 1] * d[..., 0]

    def margin(self, point) -> tuple[float, int]:
        """(smallest signed distance [m], index of that least-stable edge)."""
        dist = self.edge_distances(point)
        i = int(np.argmin(dist))
        return float(dist[i]), i

    def contains(self, point, margin: float = 0.0) -> bool:
        return bool(np.all(self.edge_distances(point) >= margin))


def _signed_area(v: np.ndarray) -> float:
    x, y = v[:, 0], v[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def convex_hull(points: np.ndarray) -> list[int]:
    """Indices of the convex hull of 2-D points, counter-clockwise (Andrew's monotone chain)."""
    pts = np.asarray(points, float)
    order = sorted(range(len(pts)), key=lambda i: (pts[i, 0], pts[i, 1]))

    def cross(o, a, b):
        return ((pts[a, 0] - pts[o, 0]) * (pts[b, 1] - pts[o, 1])
                - (pts[a, 1] - pts[o, 1]) * (pts[b, 0] - pts[o, 0]))
    lower: list[int] = []
    upper: list[int] = []
    for i in order:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], i) <= 1e-12:
            lower.pop()
        lower.append(i)
    for i in reversed(order):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], i) <= 1e-12:
            upper.pop()
        upper.append(i)
    return lower[:-1] + upper[:-1]


def polygon_from_points(points, names) -> SupportPolygon:
    pts = np.asarray(points, float)[:, :2]
    hull = convex_hull(pts)
    return SupportPolygon(pts[hull], tuple(names[i] for i in hull))


def _rpy_matrix(r: float, p: float, y: float) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = (math.cos(r), math.sin(r), math.cos(p), math.sin(p),
                              math.cos(y), math.sin(y))
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def contact_points_from_urdf(urdf_text: str, links=SUPPORT_LINKS) -> dict[str, np.ndarray]:
    """Ground contact point (x, y, 0) [m] in base_link of each support link at the neutral pose:
    the ground under the centre of its (first) collision geometry, i.e. under a wheel's axle
    and under a caster's sphere."""
    urdf = parse_urdf(urdf_text)
    parent_of = {j.child: j for j in urdf.joints.values()}
    out = {}
    for name in links:
        if name not in urdf.collision_origins:
            raise ValueError(f'URDF lacks support link {name!r} (with a collision geometry)')
        xyz, rpy = urdf.collision_origins[name]
        R, p = _rpy_matrix(*rpy), np.array(xyz)
        link = name
        while link != BASE_LINK:
            if link not in parent_of:
                raise ValueError(f'support link {name!r} is not below {BASE_LINK!r}')
            joint = parent_of[link]
            Rj = _rpy_matrix(*joint.rpy)
            R, p = Rj @ R, Rj @ p + np.array(joint.xyz)
            link = joint.parent
        out[name] = np.array([p[0], p[1], 0.0])
    return out


def support_polygon_from_urdf(urdf_text: str) -> SupportPolygon:
    contacts = contact_points_from_urdf(urdf_text)
    names = list(contacts)
    return polygon_from_points(np.array([contacts[n] for n in names]), names)


@dataclass(frozen=True)
class ForceAngle:
    """Force-angle measure per edge (same order as the polygon's edges)."""
    beta: np.ndarray       # (n,) theta |d| |f*| [rad N m]
    theta: np.ndarray      # (n,) signed angle [rad]
    minimum: float         # min beta [rad N m]
    edge: int              # its edge index


def _cross(u, v):
    return (u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0])


def _dot(u, v) -> float:
    return u[0] * v[0] + u[1] * v[1] + u[2] * v[2]


def force_angle(polygon: SupportPolygon, com, net_force, net_moment) -> ForceAngle:
    """Papadopoulos-Rey measure for the COM (3,) [m], the net force [N] on the robot at its COM
    and the net moment [N m] about it, support reactions excluded, all in base_link.

    Plain-float arithmetic (it runs at 1 kHz in the observer node; numpy's cross on 3-vectors
    costs more than the whole formula)."""
    c = tuple(float(x) for x in com)
    f_r = tuple(float(x) for x in net_force)
    n_r = tuple(float(x) for x in net_moment)
    verts = polygon.vertices
    n = len(verts)
    beta, theta = np.zeros(n), np.zeros(n)
    for i in range(n):
        x0, y0 = float(verts[i][0]), float(verts[i][1])
        x1, y1 = float(verts[(i + 1) % n][0]), float(verts[(i + 1) % n][1])
        length = math.hypot(x1 - x0, y1 - y0)
        a = ((x1 - x0) / length, (y1 - y0) / length, 0.0)
        r = (x1 - c[0], y1 - c[1], -c[2])
        ar = _dot(a, r)
        l_vec = (r[0] - a[0] * ar, r[1] - a[1] * ar, r[2])
        l_norm = math.sqrt(_dot(l_vec, l_vec))
        l_hat = (l_vec[0] / l_norm, l_vec[1] / l_norm, l_vec[2] / l_norm)
        af = _dot(a, f_r)
        an = _dot(a, n_r)
        la = _cross(l_hat, a)          # l^ x n_i = (a . n_r) (l^ x a)
        k = an / l_norm
        f_star = (f_r[0] - a[0] * af + k * la[0], f_r[1] - a[1] * af + k * la[1],
                  f_r[2] + k * la[2])
        f_norm = math.sqrt(_dot(f_star, f_star))
        if f_norm < 1e-12:
            continue
        f_hat = (f_star[0] / f_norm, f_star[1] / f_norm, f_star[2] / f_norm)
        sigma = 1.0 if _dot(_cross(l_hat, f_hat), a) > 0 else -1.0
        theta[i] = sigma * math.acos(max(-1.0, min(1.0, _dot(f_hat, l_hat))))
        lf = _dot(l_vec, f_hat)
        d = (-l_vec[0] + lf * f_hat[0], -l_vec[1] + lf * f_hat[1], -l_vec[2] + lf * f_hat[2])
        beta[i] = theta[i] * math.sqrt(_dot(d, d)) * f_norm
    k = int(np.argmin(beta))
    return ForceAngle(beta=beta, theta=theta, minimum=float(beta[k]), edge=k)


def force_angle_from_zmp(polygon: SupportPolygon, com, zmp, ground_force) -> ForceAngle:
    """The measure from a ZMP estimate: the ground reaction `ground_force` [N] acts at `zmp`;
    COM, ZMP and force in base_link."""
    c = tuple(float(x) for x in com)
    F = tuple(float(x) for x in ground_force)
    r = (float(zmp[0]) - c[0], float(zmp[1]) - c[1], -c[2])
    moment = _cross(r, F)
    return force_angle(polygon, c, (-F[0], -F[1], -F[2]),
                       (-moment[0], -moment[1], -moment[2]))
