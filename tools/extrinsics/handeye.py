"""Camera↔body and marker↔platform transforms from attitude + marker poses (pure math).

Thesis Appendix D measures ``ᵇⁱT_Cᵢ`` and ``ᵖT_M`` (Table D.1) with motion
capture, eqs. (D.1)–(D.4).  Without it, on the bench:

* The platform stands still and level; each multirotor is tilted by hand
  about its spherical joint (its leg resting), so its body origin — the
  joint, where the model puts the multirotor's centre of mass — stays fixed.
  With the world origin at the joint and PX4's attitude ``ʷR_bₖ`` (z-up
  world, any yaw reference), every camera frame gives
  ``[ʷR_bₖ, 0] · ᵇT_C · ᶜT_Mₖ = ʷT_M`` (constant): the robot-world hand-eye
  problem ``Aₖ X Bₖ = Z`` with ``X = ᵇT_C``, ``Z = ʷT_M``.  Closed form by
  ``cv2.calibrateRobotWorldHandEye`` (Shah), then a robust least-squares
  refinement of all twelve parameters on the marker-pose residuals.
  The rotation excitation must span all three body axes
  (:func:`check_excitation` refuses naming the missing one).
* ``Z`` puts the joint in the marker frame, ``ᴹp_Jᵢ = −R_Zᵀ t_Z``, and the
  vertical in the marker frame, ``ᴹuᵢ = R_Zᵀ e_z`` (both independent of PX4's
  yaw reference).  The joints' positions in the platform frame follow from
  the robot geometry and the leg angles, ``ᵖp_Jᵢ(θᵢ)`` (eqs. 2.5, 2.9): with
  two or more agents, ``ᵖT_M`` is fitted so that ``ᵖR_M ᴹp_Jᵢ + ᵖp_M =
  ᵖp_Jᵢ(θᵢ)`` (θᵢ estimated too) and ``ᵖR_M ᴹuᵢ = e_z`` (platform level).

Confidence intervals come from a moving-block bootstrap over the views
(blocks of consecutive views resampled with replacement, refitted); rotations are reported as the per-axis rotation
vector of the deviation from the estimate (deg), translations per axis (mm).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import cv2
import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation, Slerp

from onboard.estimation.transforms import hom

Array = NDArray[np.float64]

__all__ = [
    "Calibration",
    "Excitation",
    "ExcitationError",
    "HandEyeError",
    "Interval",
    "MarkerFit",
    "PivotFit",
    "attitude_at",
    "bootstrap",
    "calibrate",
    "check_excitation",
    "excitation",
    "solve_marker",
    "solve_pivot",
    "still_samples",
]

AXES = ("x (roll)", "y (pitch)", "z (yaw)")


class HandEyeError(ValueError):
    """The data cannot give the transform (one line)."""


class ExcitationError(HandEyeError):
    """The motion does not rotate the body about every axis (one line naming the axis)."""


def _mean_rotation(R: Array) -> Array:
    U, _s, Vt = np.linalg.svd(R.sum(axis=0))
    M = U @ Vt
    if np.linalg.det(M) < 0:
        M = U @ np.diag([1, 1, -1]) @ Vt
    return M


@dataclass(frozen=True)
class Excitation:
    """Rotation spread of the body: std [deg] about each body axis and about the weakest direction."""

    std_deg: tuple[float, float, float]
    weakest_deg: float
    weakest_axis: Array  # unit vector, body frame

    @property
    def weakest_name(self) -> str:
        return AXES[int(np.argmax(np.abs(self.weakest_axis)))]


def excitation(R_wb: Array) -> Excitation:
    """How much the attitudes ``R_wb`` (N,3,3) rotate about each body axis."""
    Rm = _mean_rotation(R_wb)
    r = Rotation.from_matrix(np.einsum("ji,njk->nik", Rm, R_wb)).as_rotvec()  # body-frame rotation vectors
    r = r - r.mean(axis=0)
    C = r.T @ r / max(len(r) - 1, 1)
    w, V = np.linalg.eigh(C)
    return Excitation(tuple(float(np.degrees(np.sqrt(max(C[i, i], 0.0)))) for i in range(3)),
                      float(np.degrees(np.sqrt(max(w[0], 0.0)))), V[:, 0])


def check_excitation(R_wb: Array, min_std_deg: float = 2.5, who: str = "") -> Excitation:
    """Refuse (:class:`ExcitationError`) when the weakest rotation direction spreads less than ``min_std_deg``."""
    ex = excitation(R_wb)
    if ex.weakest_deg < min_std_deg:
        pre = f"{who}: " if who else ""
        raise ExcitationError(
            f"{pre}the motion does not excite body axis {ex.weakest_name}: rotation spread {ex.weakest_deg:.1f} deg "
            f"< {min_std_deg:g} deg (std) about {np.array2string(ex.weakest_axis, precision=2)}; tilt the "
            f"multirotor about its spherical joint by +-10..20 deg about every axis (roll, pitch and yaw)")
    return ex


def still_samples(t: Array, R_wb: Array, max_rate_dps: float = 30.0) -> NDArray[np.bool_]:
    """Samples whose body rate (from the attitude series) is below ``max_rate_dps`` (less sync/blur error)."""
    if len(t) < 3:
        return np.ones(len(t), bool)
    dR = np.einsum("nji,njk->nik", R_wb[:-1], R_wb[1:])
    w = np.degrees(np.linalg.norm(Rotation.from_matrix(dR).as_rotvec(), axis=1)) / np.maximum(np.diff(t), 1e-6)
    rate = np.maximum(np.concatenate(([w[0]], w)), np.concatenate((w, [w[-1]])))
    return rate <= max_rate_dps


# --- camera <-> body: the pivot hand-eye --------------------------------------------------------------------


@dataclass(frozen=True)
class PivotFit:
    """``body_T_cam`` (ᵇT_C), ``world_T_marker`` (ʷT_M, world origin at the joint), per-view residuals."""

    body_T_cam: Array
    world_T_marker: Array
    resid_pos_mm: Array
    resid_rot_deg: Array
    used: NDArray[np.bool_]

    @property
    def joint_in_marker(self) -> Array:
        """``ᴹp_J``: the spherical joint (body origin) in the marker frame."""
        return -self.world_T_marker[:3, :3].T @ self.world_T_marker[:3, 3]

    @property
    def up_in_marker(self) -> Array:
        """``ᴹu``: the world vertical (z-up) in the marker frame."""
        return self.world_T_marker[2, :3].copy()


def _pivot_predict(x: Array, R_wb: Array) -> tuple[Array, Array]:
    """Predicted ``ᶜT_M`` = X⁻¹ A⁻¹ Z for parameters x = [rv_X, t_X, rv_Z, t_Z]."""
    RX = Rotation.from_rotvec(x[0:3]).as_matrix()
    RZ = Rotation.from_rotvec(x[6:9]).as_matrix()
    tX, tZ = x[3:6], x[9:12]
    # ᶜT_M = X⁻¹ [R_wbᵀ, 0] Z  ->  R = R_Xᵀ R_wbᵀ R_Z,  t = R_Xᵀ (R_wbᵀ t_Z − t_X)
    R = np.einsum("ji,nkj,kl->nil", RX, R_wb, RZ)
    t = np.einsum("ji,nkj,k->ni", RX, R_wb, tZ) - RX.T @ tX
    return R, t


def _pivot_residuals(x: Array, R_wb: Array, R_cm: Array, t_cm: Array, sig_p: float, sig_r: float) -> Array:
    R, t = _pivot_predict(x, R_wb)
    dr = Rotation.from_matrix(np.einsum("nji,njk->nik", R_cm, R)).as_rotvec()
    return np.concatenate(((t - t_cm).ravel() / sig_p, dr.ravel() / sig_r))


def _closed_form(R_wb: Array, T_cm: Array) -> Array:
    """Shah's closed form (OpenCV) as the starting point: x = [rv_X, t_X, rv_Z, t_Z]."""
    # OpenCV: world = marker, cam = camera, base = pivot world, gripper = body
    R_b2g = np.transpose(R_wb, (0, 2, 1))
    t_b2g = np.zeros((len(R_wb), 3))
    R_w2c, t_w2c = T_cm[:, :3, :3], T_cm[:, :3, 3]
    R_b2w, t_b2w, R_g2c, t_g2c = cv2.calibrateRobotWorldHandEye(
        list(R_w2c), list(t_w2c.reshape(-1, 3, 1)), list(R_b2g), list(t_b2g.reshape(-1, 3, 1)))
    X = np.linalg.inv(hom(R_g2c, t_g2c.ravel()))  # ᵇT_C = (ᶜT_b)⁻¹
    Z = np.linalg.inv(hom(R_b2w, t_b2w.ravel()))  # ʷT_M = (ᴹT_w)⁻¹
    return np.concatenate((Rotation.from_matrix(X[:3, :3]).as_rotvec(), X[:3, 3],
                           Rotation.from_matrix(Z[:3, :3]).as_rotvec(), Z[:3, 3]))


def solve_pivot(R_wb: Array, T_cm: Array, x0: Array | None = None, sig_pos_m: float = 0.003,
                sig_rot_deg: float = 0.5, outlier_deg: float = 5.0, outlier_mm: float = 50.0) -> PivotFit:
    """``ᵇT_C`` and ``ʷT_M`` from attitudes ``R_wb`` (N,3,3) and marker poses ``T_cm`` (N,4,4) about a fixed joint.

    Views whose residual exceeds ``outlier_deg`` / ``outlier_mm`` after a first
    robust fit (e.g. a flipped IPPE solution) are left out of the final fit.
    """
    R_wb, T_cm = np.asarray(R_wb, float), np.asarray(T_cm, float)
    if len(R_wb) != len(T_cm) or len(R_wb) < 6:
        raise HandEyeError(f"{len(R_wb)} views with attitude and marker pose: need at least 6")
    x = _closed_form(R_wb, T_cm) if x0 is None else np.asarray(x0, float)
    R_cm, t_cm = T_cm[:, :3, :3], T_cm[:, :3, 3]
    sr = np.radians(sig_rot_deg)
    used = np.ones(len(R_wb), bool)
    for _pass in range(2):
        res = least_squares(_pivot_residuals, x, args=(R_wb[used], R_cm[used], t_cm[used], sig_pos_m, sr),
                            loss="soft_l1", f_scale=3.0, x_scale="jac")
        x = res.x
        R, t = _pivot_predict(x, R_wb)
        ep = np.linalg.norm(t - t_cm, axis=1) * 1e3
        er = np.degrees(np.linalg.norm(Rotation.from_matrix(np.einsum("nji,njk->nik", R_cm, R)).as_rotvec(), axis=1))
        new_used = (er <= outlier_deg) & (ep <= outlier_mm)
        if new_used.sum() < 6:
            raise HandEyeError(f"only {int(new_used.sum())} of {len(R_wb)} views fit one camera mounting: "
                               "is the joint really fixed and the platform still?")
        if np.array_equal(new_used, used):
            break
        used = new_used
    X = hom(Rotation.from_rotvec(x[0:3]).as_matrix(), x[3:6])
    Z = hom(Rotation.from_rotvec(x[6:9]).as_matrix(), x[9:12])
    return PivotFit(X, Z, ep, er, used)


# --- marker <-> platform -------------------------------------------------------------------------------------


@dataclass(frozen=True)
class MarkerFit:
    """``platform_T_marker`` (ᵖT_M) and the fitted leg angles θᵢ [rad]; joint residuals [mm]."""

    platform_T_marker: Array
    theta_rad: Array
    resid_mm: Array


JointFn = Callable[[int, float], Array]  # (agent, θ) -> ᵖp_J (3,)


def solve_marker(agents: list[int], joint_in_marker: list[Array], up_in_marker: list[Array], joint_fn: JointFn,
                 theta0_rad: float, sig_pos_m: float = 0.002, level_sigma_deg: float = 0.2,
                 x0: Array | None = None) -> MarkerFit:
    """``ᵖT_M`` from the joints seen in the marker frame (see the module docstring); needs >= 2 agents."""
    if len(set(agents)) < 2:
        raise HandEyeError(f"the marker transform needs the pivots of at least 2 agents, got {sorted(set(agents))}")
    m = np.asarray(joint_in_marker, float)
    u = np.asarray(up_in_marker, float)
    u = u / np.linalg.norm(u, axis=1, keepdims=True)
    n = len(agents)
    sl = np.radians(level_sigma_deg)
    ez = np.array([0.0, 0.0, 1.0])

    def resid(x: Array) -> Array:
        R = Rotation.from_rotvec(x[:3]).as_matrix()
        J = np.stack([joint_fn(a, th) for a, th in zip(agents, x[6:])])
        return np.concatenate((((m @ R.T + x[3:6]) - J).ravel() / sig_pos_m, ((u @ R.T) - ez).ravel() / sl))

    if x0 is None:
        # start: align the joints' centroid/directions (Kabsch on the joints at θ0, then the vertical)
        J0 = np.stack([joint_fn(a, theta0_rad) for a in agents])
        P = np.vstack((m - m.mean(0), u.mean(0)[None] * np.linalg.norm(m - m.mean(0), axis=1).mean()))
        Q = np.vstack((J0 - J0.mean(0), ez[None] * np.linalg.norm(J0 - J0.mean(0), axis=1).mean()))
        U, _s, Vt = np.linalg.svd(P.T @ Q)
        D = np.diag([1, 1, np.sign(np.linalg.det(Vt.T @ U.T))])
        R0 = Vt.T @ D @ U.T
        x0 = np.concatenate((Rotation.from_matrix(R0).as_rotvec(), J0.mean(0) - R0 @ m.mean(0), np.full(n, theta0_rad)))
    res = least_squares(resid, np.asarray(x0, float), x_scale="jac")
    R = Rotation.from_rotvec(res.x[:3]).as_matrix()
    J = np.stack([joint_fn(a, th) for a, th in zip(agents, res.x[6:])])
    r_mm = np.linalg.norm(m @ R.T + res.x[3:6] - J, axis=1) * 1e3
    return MarkerFit(hom(R, res.x[3:6]), res.x[6:].copy(), r_mm)


# --- bootstrap and the whole calibration ----------------------------------------------------------------------


@dataclass(frozen=True)
class Interval:
    """95 % bootstrap intervals of a transform's deviation from its estimate: rotation [deg], translation [mm]."""

    rot_lo_deg: Array
    rot_hi_deg: Array
    pos_lo_mm: Array
    pos_hi_mm: Array

    @property
    def rot_half_deg(self) -> float:
        return float(np.max((self.rot_hi_deg - self.rot_lo_deg) / 2))

    @property
    def pos_half_mm(self) -> float:
        return float(np.max((self.pos_hi_mm - self.pos_lo_mm) / 2))


def _interval(T_hat: Array, Ts: list[Array]) -> Interval:
    dr = np.degrees(np.array([Rotation.from_matrix(T_hat[:3, :3].T @ T[:3, :3]).as_rotvec() for T in Ts]))
    dp = np.array([(T[:3, 3] - T_hat[:3, 3]) * 1e3 for T in Ts])
    lo_r, hi_r = np.percentile(dr, [2.5, 97.5], axis=0)
    lo_p, hi_p = np.percentile(dp, [2.5, 97.5], axis=0)
    return Interval(lo_r, hi_r, lo_p, hi_p)


def bootstrap(R_wb: Array, T_cm: Array, fit: PivotFit, n: int = 100, seed: int = 0, block: int = 20
              ) -> tuple[Interval, list[PivotFit]]:
    """Moving-block bootstrap of the used views (blocks of ``block`` consecutive views, so that the
    detector's slowly varying errors along the motion are resampled together); ``n`` refits.

    Returns the 95 % intervals of ``ᵇT_C`` and the refits (for the marker transform's interval).
    """
    rng = np.random.default_rng(seed)
    idx = np.flatnonzero(fit.used)
    L = max(1, min(block, idx.size // 4))
    x0 = np.concatenate((Rotation.from_matrix(fit.body_T_cam[:3, :3]).as_rotvec(), fit.body_T_cam[:3, 3],
                         Rotation.from_matrix(fit.world_T_marker[:3, :3]).as_rotvec(), fit.world_T_marker[:3, 3]))
    fits = []
    nb = int(np.ceil(idx.size / L))
    for _ in range(n):
        starts = rng.integers(0, idx.size - L + 1, size=nb)
        s = idx[(starts[:, None] + np.arange(L)[None, :]).ravel()[: idx.size]]
        R_cm, t_cm = T_cm[s, :3, :3], T_cm[s, :3, 3]
        res = least_squares(_pivot_residuals, x0, args=(R_wb[s], R_cm, t_cm, 0.003, np.radians(0.5)),
                            method="lm", x_scale="jac")
        x = res.x
        fits.append(PivotFit(hom(Rotation.from_rotvec(x[0:3]).as_matrix(), x[3:6]),
                             hom(Rotation.from_rotvec(x[6:9]).as_matrix(), x[9:12]),
                             np.zeros(0), np.zeros(0), np.ones(0, bool)))
    return _interval(fit.body_T_cam, [f.body_T_cam for f in fits]), fits


@dataclass
class Calibration:
    """Per agent ``ᵇT_C`` with intervals; ``ᵖT_M`` with its interval when >= 2 agents were tilted."""

    body_T_cam: dict[int, Array]
    body_T_cam_ci: dict[int, Interval]
    pivots: dict[int, PivotFit]
    excitation: dict[int, Excitation]
    platform_T_marker: Array | None = None
    platform_T_marker_ci: Interval | None = None
    marker_fit: MarkerFit | None = None
    notes: list[str] = field(default_factory=list)


def calibrate(samples: dict[int, tuple[Array, Array]], joint_fn: JointFn | None = None, theta0_rad: float = 0.785,
              n_boot: int = 100, seed: int = 0, min_std_deg: float = 2.5, level_sigma_deg: float = 0.2) -> Calibration:
    """The whole Appendix D set from bench pivots: ``samples[agent] = (R_wb (N,3,3), T_cm (N,4,4))``.

    ``joint_fn(agent, θ)`` gives the joint in the platform frame (robot
    geometry); without it, or with one agent, ``ᵖT_M`` is not estimated.
    """
    cal = Calibration({}, {}, {}, {})
    boots: dict[int, list[PivotFit]] = {}
    for a, (R_wb, T_cm) in sorted(samples.items()):
        cal.excitation[a] = check_excitation(R_wb, min_std_deg, who=f"agent {a}")
        fit = solve_pivot(R_wb, T_cm)
        ci, fits = bootstrap(R_wb, T_cm, fit, n_boot, seed + a)
        cal.body_T_cam[a], cal.body_T_cam_ci[a], cal.pivots[a] = fit.body_T_cam, ci, fit
        boots[a] = fits
    agents = sorted(samples)
    if joint_fn is None or len(agents) < 2:
        cal.notes.append("marker transform not estimated: needs the robot geometry and the pivots of >= 2 agents")
        return cal
    mf = solve_marker(agents, [cal.pivots[a].joint_in_marker for a in agents],
                      [cal.pivots[a].up_in_marker for a in agents], joint_fn, theta0_rad,
                      level_sigma_deg=level_sigma_deg)
    x0 = np.concatenate((Rotation.from_matrix(mf.platform_T_marker[:3, :3]).as_rotvec(),
                         mf.platform_T_marker[:3, 3], mf.theta_rad))
    Ys = []
    for b in range(n_boot):
        fb = [boots[a][b] for a in agents]
        Ys.append(solve_marker(agents, [f.joint_in_marker for f in fb], [f.up_in_marker for f in fb], joint_fn,
                               theta0_rad, level_sigma_deg=level_sigma_deg, x0=x0).platform_T_marker)
    cal.platform_T_marker, cal.marker_fit = mf.platform_T_marker, mf
    cal.platform_T_marker_ci = _interval(mf.platform_T_marker, Ys)
    return cal


def attitude_at(t_att: Array, q_att: Array, t: Array) -> Array:
    """PX4 attitudes (w-first quaternions) interpolated (slerp) at times ``t`` -> rotation matrices."""
    rot = Rotation.from_quat(np.asarray(q_att, float)[:, [1, 2, 3, 0]])
    t = np.clip(t, t_att[0], t_att[-1])
    return Slerp(t_att, rot)(t).as_matrix()
