"""Available thrust set (ATS) of one multirotor: sphere ∩ cone, discretised.

Continuous set (paper eq. 11, thesis eq. 5.7)::

    T = { f ∈ R³ : ‖f‖ ≤ f_max,  zᵀf ≥ ‖f‖ cos γ_max }

Discretisation (thesis 5.3.2): the cone apex, ``n_c`` points of the circle
where the cone meets the sphere (eq. 5.9) and the points of Deserno's regular
placement on the sphere that fall in the spherical cap ``ϑ ≤ γ_max`` (eq. 5.10
and the algorithm that follows it; Deserno 2004). The polytope is their convex
hull (V-representation, eq. 5.11); its H-representation (eq. 5.18) comes from
the hull with coplanar triangles merged into one half-space each.

The thesis' presets are 17 vertices (``n_c = 12, n_s = 4``) and 38 vertices
(``n_c = 24, n_s = 13``). Deserno's algorithm is parametrised by the number
``N`` of points on the *whole* sphere; ``N = 37`` and ``N = 161`` are the
values that give 4 and 13 cap points and the thesis' coverages
(Table 5.1: 90.3 % / 96.4 %; here 90.45 % / 96.51 %).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import ConvexHull

from onboard.wrench.errors import WrenchInputError

Array = NDArray[np.float64]

#: Presets of thesis Table 5.1: vertices -> (n_c, Deserno N on the full sphere).
PRESETS: dict[int, tuple[int, int]] = {17: (12, 37), 38: (24, 161)}


def deserno_sphere(n_points: int) -> Array:
    """Deserno's regular placement on the unit sphere: ``(ϑ, φ)`` rows, shape (n_s, 2).

    ``a = 4π/N``, ``d = √a``, ``M_ϑ = round(π/d)``, ``d_ϑ = π/M_ϑ``, ``d_φ = a/d_ϑ``;
    circles of latitude ``ϑ = π(j+½)/M_ϑ`` carry ``M_φ = round(2π sin ϑ / d_φ)``
    points at ``φ = 2πk/M_φ`` (thesis 5.3.2). The count is close to ``N``.
    """
    if int(n_points) != n_points or n_points < 2:
        raise WrenchInputError(f"Deserno point count must be an integer >= 2, got {n_points!r}")
    a = 4.0 * math.pi / n_points
    d = math.sqrt(a)
    m_theta = round(math.pi / d)
    d_theta = math.pi / m_theta
    d_phi = a / d_theta
    out = []
    for j in range(m_theta):
        th = math.pi * (j + 0.5) / m_theta
        m_phi = round(2.0 * math.pi * math.sin(th) / d_phi)
        for k in range(m_phi):
            out.append((th, 2.0 * math.pi * k / m_phi))
    return np.asarray(out, dtype=float).reshape(-1, 2)


def exact_volume(f_max: float, gamma: float) -> float:
    """Volume of the continuous ATS (spherical sector), ``V = ⅔π f_max² h``,
    ``h = f_max(1 − cos γ)`` (thesis eq. 5.24)."""
    return 2.0 / 3.0 * math.pi * f_max**2 * f_max * (1.0 - math.cos(gamma))


def _check_limits(f_max: float, gamma: float) -> None:
    if not (isinstance(f_max, (int, float, np.floating)) and math.isfinite(f_max) and f_max > 0):
        raise WrenchInputError(f"thrust limit f_max = {f_max!r} N: must be a finite number > 0")
    if not (isinstance(gamma, (int, float, np.floating)) and math.isfinite(gamma) and 0 < gamma < math.pi / 2):
        raise WrenchInputError(
            f"tilt limit gamma_max = {math.degrees(gamma) if math.isfinite(gamma) else gamma!r} deg: "
            "must be in (0, 90) deg"
        )


@dataclass(frozen=True)
class ThrustSet:
    """Discretised ATS in V- and H-representation (world frame F_0, z up).

    ``A f <= b`` holds for every point of the polytope; rows of ``A`` are unit
    normals, one per merged facet (eq. 5.18). ``edges`` are the polytope's true
    edges (index pairs into ``vertices``), used to slice the set by a plane.
    """

    f_max: float  #: [N]
    gamma: float  #: γ_max [rad]
    n_c: int  #: cone-circle points (eq. 5.9)
    n_s: int  #: sphere points inside the cap
    vertices: Array  #: (n_v, 3) [N]
    A: Array  #: (n_h, 3) unit outward normals
    b: Array  #: (n_h,) offsets [N]
    edges: Array = field(repr=False)  #: (n_e, 2) vertex indices
    volume: float = 0.0  #: polytope volume [N³]
    n_triangles: int = 0  #: facets before merging coplanar triangles (2 n_v − 4)

    @property
    def n_vertices(self) -> int:
        return int(self.vertices.shape[0])

    @property
    def n_halfspaces(self) -> int:
        return int(self.A.shape[0])

    @property
    def exact_volume(self) -> float:
        """Volume of the continuous set (5.24)."""
        return exact_volume(self.f_max, self.gamma)

    @property
    def coverage(self) -> float:
        """Polytope volume / exact volume (Table 5.1 'precision'), in [0, 1]."""
        return self.volume / self.exact_volume

    def scaled(self, k: float) -> "ThrustSet":
        """The same discretisation for ``k·f_max`` (every vertex scaled by k > 0)."""
        if not (math.isfinite(k) and k > 0):
            raise WrenchInputError(f"scale factor k = {k!r}: must be > 0")
        return ThrustSet(
            f_max=self.f_max * k, gamma=self.gamma, n_c=self.n_c, n_s=self.n_s,
            vertices=self.vertices * k, A=self.A, b=self.b * k, edges=self.edges,
            volume=self.volume * k**3, n_triangles=self.n_triangles,
        )

    def contains(self, f: Array, tol: float = 1e-9) -> bool | Array:
        """``A f <= b + tol`` for one thrust (3,) or many (..., 3)."""
        f = np.asarray(f, dtype=float)
        ok = np.all(f @ self.A.T <= self.b + tol * self.f_max, axis=-1)
        return bool(ok) if ok.ndim == 0 else ok


def _hrep_and_edges(V: Array) -> tuple[Array, Array, Array, float, int]:
    """Merged facets (A, b), true edges and volume of ``conv(V)`` (3-D)."""
    hull = ConvexHull(V)
    eq = hull.equations  # rows [n, -b] with n·x + eq[3] <= 0 inside
    scale = float(np.max(np.abs(V)))
    # Merge coplanar triangles: group identical (normal, offset) rows.
    keys = np.round(np.c_[eq[:, :3], eq[:, 3] / scale] * 1e7).astype(np.int64)
    _, first, label = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    label = label.ravel()
    A = eq[first, :3]
    b = -eq[first, 3]
    # True edges: triangle edges whose two triangles lie on different merged facets.
    edges = set()
    for t, simplex in enumerate(hull.simplices):
        for k in range(3):
            nb = hull.neighbors[t, k]  # neighbour opposite vertex k
            if label[nb] == label[t]:
                continue
            e = tuple(sorted(int(v) for v in np.delete(simplex, k)))
            edges.add(e)
    used = np.unique(np.asarray(sorted(edges)).ravel())
    if used.shape[0] != V.shape[0]:
        raise WrenchInputError("thrust-set discretisation has points that are not vertices of its hull")
    return A, b, np.asarray(sorted(edges), dtype=np.int64), float(hull.volume), int(hull.simplices.shape[0])


def make_thrust_set(f_max: float, gamma: float, n_c: int = 12, n_sphere: int = 37) -> ThrustSet:
    """Discretised ATS for limits ``f_max`` [N], ``gamma`` [rad] (thesis 5.3.2).

    ``n_c`` cone-circle points (eq. 5.9, ``α = 2πj/n_c``), and the points of
    Deserno's placement of ``n_sphere`` points on the sphere that lie in the cap
    ``ϑ <= γ`` (eq. 5.10), plus the apex.
    """
    _check_limits(f_max, gamma)
    if int(n_c) != n_c or n_c < 3:
        raise WrenchInputError(f"cone-circle point count n_c = {n_c!r}: must be an integer >= 3")
    sg, cg = math.sin(gamma), math.cos(gamma)
    al = 2.0 * math.pi * np.arange(1, n_c + 1) / n_c
    circle = f_max * np.c_[sg * np.sin(al), sg * np.cos(al), np.full(n_c, cg)]  # (5.9)
    sph = deserno_sphere(n_sphere)
    cap = sph[sph[:, 0] <= gamma * (1 - 1e-12)]
    th, ph = cap[:, 0], cap[:, 1]
    sphere = f_max * np.c_[np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)]  # (5.10)
    V = np.vstack([np.zeros((1, 3)), circle, sphere])
    A, b, edges, vol, ntri = _hrep_and_edges(V)
    return ThrustSet(
        f_max=float(f_max), gamma=float(gamma), n_c=int(n_c), n_s=int(cap.shape[0]),
        vertices=V, A=A, b=b, edges=edges, volume=vol, n_triangles=ntri,
    )


def preset_thrust_set(f_max: float, gamma: float, n_vertices: int = 17) -> ThrustSet:
    """The thesis' 17- or 38-vertex ATS (Table 5.1)."""
    if n_vertices not in PRESETS:
        raise WrenchInputError(f"ATS preset {n_vertices!r}: choose one of {sorted(PRESETS)} vertices")
    n_c, n_sph = PRESETS[n_vertices]
    ts = make_thrust_set(f_max, gamma, n_c, n_sph)
    assert ts.n_vertices == n_vertices
    return ts
