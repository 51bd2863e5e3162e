"""Modal analysis of the time-averaged linear system, and the RK4 stability bound.

* :func:`drivetrain_modes` - the whole drivetrain (69 DOF) with mean mesh stiffness.
* :func:`modal_damping` / :func:`drivetrain_damping` - modal damping ratio of every mode
  from the damped linear system (complex eigenvalues of the first-order form, paired
  with the undamped modes), and the proportional-damping estimate.
* :func:`mesh_excited_modes` - the modes the mesh frequencies and their harmonics
  reach over an operating range (the band docs/model.md states the damping for).
* :func:`planetary_stage_modes` - one Lin & Parker planetary stage from any parameter
  set (masses, I/r^2, base radii, mesh stiffness, support stiffness, pressure angle,
  planet count), for checks against the published modal structure (rotational,
  translational and planet modes; Lin & Parker 1999).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .assembly import Model, lin_parker_terms

__all__ = [
    "Modes",
    "ModalDamping",
    "MeshExcitedModes",
    "drivetrain_modes",
    "modal_damping",
    "drivetrain_damping",
    "mesh_excited_modes",
    "strain_energy_fractions",
    "planetary_stage_modes",
    "max_stable_dt",
    "RK4_STABILITY_IMAG",
    "StepTooLargeError",
]

#: RK4's stability interval on the imaginary axis: |lambda dt| <= 2 sqrt(2)
RK4_STABILITY_IMAG = 2.0 * math.sqrt(2.0)


class StepTooLargeError(ValueError):
    """dt is above the RK4 stability bound of the highest natural frequency."""


@dataclass(frozen=True)
class Modes:
    frequencies: np.ndarray  #: natural frequencies [Hz], ascending, shape (n_dof,)
    shapes: np.ndarray  #: mass-normalised mode shapes, columns, shape (n_dof, n_dof)
    rigid: np.ndarray  #: indices of rigid-body modes (frequency below 1e-3 Hz)


def _modes(K: np.ndarray, M: np.ndarray) -> Modes:
    """Undamped modes of (K, M); ``M`` the diagonal (n,) or the full matrix (n, n)."""
    # SciPy loads where it is used: the package's import (and the command line's start)
    # does not pay for it
    from scipy.linalg import eigh

    w2, v = eigh(K, np.diag(M) if np.ndim(M) == 1 else M)
    w2 = np.where(w2 < 0, 0.0, w2)
    f = np.sqrt(w2) / (2 * math.pi)
    return Modes(f, v, np.nonzero(f < 1e-3)[0])


def drivetrain_modes(model: Model, stiffness: str = "mean") -> Modes:
    """Modes of the whole drivetrain; ``stiffness``: "mean" or "max" (TVMS peak)."""
    k = model.element_stiffness().copy()
    if stiffness == "max":
        for m in model.meshes:
            k[m.element] = m.k_mean + np.sum(np.hypot(m.k_sin, m.k_cos))
    elif stiffness != "mean":
        raise ValueError("stiffness must be 'mean' or 'max'")
    return _modes(model.mean_stiffness_matrix(k), model.mass)


@dataclass(frozen=True)
class ModalDamping:
    """Modal damping of a linear system ``M q'' + C q' + K q = 0``, mode by mode.

    Every array is indexed like the undamped modes (ascending undamped frequency),
    shape (n_dof,); rigid-body modes (and an overdamped mode, which has no complex
    eigenvalue to pair with) carry NaN.
    """

    frequencies: np.ndarray  #: undamped natural frequencies [Hz]
    damping_ratio: np.ndarray  #: zeta = -Re(lambda) / |lambda| of the paired eigenvalue [-]
    proportional: np.ndarray  #: phi^T C phi / (2 omega phi^T M phi) [-]
    damped_frequencies: np.ndarray  #: Im(lambda) / 2 pi of the paired eigenvalue [Hz]
    mac: np.ndarray  #: mass-weighted modal assurance of the pairing, 0..1 [-]
    rigid: np.ndarray  #: indices of rigid-body modes


def modal_damping(
    mass: np.ndarray,
    stiffness: np.ndarray,
    damping: np.ndarray,
    modes: Modes | None = None,
) -> ModalDamping:
    """Modal damping ratio of every mode of ``M q'' + C q' + K q = 0``.

    ``mass``: the diagonal of M [kg], shape (n,), or M itself, shape (n, n);
    ``stiffness`` K [N/m] and ``damping`` C [N s/m], shape (n, n); ``modes``: the
    undamped modes of (K, M) if already computed.

    The damped eigenvalues lambda come from the first-order form
    ``d/dt [q, q'] = [[0, I], [-M^-1 K, -M^-1 C]] [q, q']``; each elastic undamped mode
    is paired with one eigenvalue of positive imaginary part by the largest
    mass-weighted modal assurance ``|phi^T M x|^2 / ((phi^T M phi)(x^H M x))`` of its
    displacement part x (an assignment, so a repeated frequency pairs one to one),
    and gets ``zeta = -Re(lambda) / |lambda|``. ``proportional`` is the estimate that
    neglects the coupling of modes by C, ``phi^T C phi / (2 omega phi^T M phi)``; the
    two agree where C is nearly proportional or the damping light.
    """
    M = np.diag(mass) if np.ndim(mass) == 1 else np.asarray(mass, float)
    K = np.asarray(stiffness, float)
    C = np.asarray(damping, float)
    n = K.shape[0]
    md = modes if modes is not None else _modes(K, M)
    w = 2 * math.pi * md.frequencies
    elastic = np.setdiff1d(np.arange(n), md.rigid)
    phi = md.shapes
    prop = np.full(n, np.nan)
    for r in elastic:
        v = phi[:, r]
        prop[r] = float(v @ C @ v) / (2.0 * w[r] * float(v @ M @ v))

    Minv = np.linalg.inv(M)
    A = np.zeros((2 * n, 2 * n))
    A[:n, n:] = np.eye(n)
    A[n:, :n] = -Minv @ K
    A[n:, n:] = -Minv @ C
    from scipy.linalg import eig
    from scipy.optimize import linear_sum_assignment

    lam, X = eig(A)
    # oscillating modes: one of each conjugate pair; rigid modes sit at lambda = 0
    tiny = 2 * math.pi * 1e-3
    cand = np.nonzero(
        (lam.imag > 1e-9 * max(1.0, float(np.max(np.abs(lam))))) & (np.abs(lam) > tiny)
    )[0]
    zeta = np.full(n, np.nan)
    fd = np.full(n, np.nan)
    mac = np.full(n, np.nan)
    if cand.size and elastic.size:
        x = X[:n, cand]
        num = np.abs(phi[:, elastic].T @ M @ x) ** 2
        den = np.outer(
            np.einsum("ir,ij,jr->r", phi[:, elastic], M, phi[:, elastic]),
            np.real(np.einsum("ir,ij,jr->r", x.conj(), M, x)),
        )
        mac_all = num / den
        # prefer the assurance, break ties between repeated modes by frequency
        fr = np.abs(lam[cand])[None, :] / w[elastic][:, None]
        cost = -mac_all + 1e-3 * np.abs(np.log(fr))
        rows, cols = linear_sum_assignment(cost)
        for i, j in zip(rows, cols, strict=True):
            r, lj = elastic[i], lam[cand[j]]
            zeta[r] = -lj.real / abs(lj)
            fd[r] = lj.imag / (2 * math.pi)
            mac[r] = mac_all[i, j]
    return ModalDamping(md.frequencies, zeta, prop, fd, mac, md.rigid)


def drivetrain_damping(model: Model) -> ModalDamping:
    """Modal damping of the mean gearbox: M, the mean-stiffness K and C = sum c g g^T.

    All meshes in contact (the linearisation about the loaded equilibrium; the contact
    law of ``reference.mesh_contact_force`` removes a mesh's stiffness and damper only
    while its teeth are apart). Arrays indexed like :func:`drivetrain_modes`, shape (69,).
    """
    K = model.mean_stiffness_matrix()
    return modal_damping(model.mass, K, model.damping_matrix(), _modes(K, model.mass))


def strain_energy_fractions(model: Model, modes: Modes | None = None) -> np.ndarray:
    """Share of each mode's strain energy held by each element, shape (n_el, 69) [-].

    ``k_e (g_e . phi_r)^2 / omega_r^2`` for mass-normalised phi_r (each column of an
    elastic mode sums to 1); rigid-body columns are 0.
    """
    md = modes if modes is not None else drivetrain_modes(model)
    w2 = (2 * math.pi * md.frequencies) ** 2
    proj = model.G @ md.shapes
    s = model.element_stiffness()[:, None] * proj**2
    out = np.zeros_like(s)
    el = np.setdiff1d(np.arange(len(w2)), md.rigid)
    out[:, el] = s[:, el] / w2[el]
    return out


@dataclass(frozen=True)
class MeshExcitedModes:
    """The modes reached by the mesh frequencies over an operating range."""

    indices: np.ndarray  #: mode indices (into :func:`drivetrain_modes`), ascending
    frequencies: np.ndarray  #: their undamped frequencies [Hz]
    excitations: tuple[tuple[tuple[int, int], ...], ...]  #: per mode: (stage 0..3, harmonic l)
    mesh_energy: np.ndarray  #: per mode: largest strain-energy share of one exciting stage [-]
    mesh_frequency_range: np.ndarray  #: (4, 2) f_n1, f_n2, f_m3, f_m4 at the range's ends [Hz]


def mesh_excited_modes(
    model: Model,
    traction_speeds: tuple[float, float] = (0.5, 5.0),
    n_harmonics: int | None = None,
    band: tuple[float, float] = (0.85, 1.15),
    min_mesh_energy: float = 0.01,
) -> MeshExcitedModes:
    """Modes the mesh excitation reaches: those with ``band[0] <= f / (l f_mesh) <= band[1]``
    for harmonic l = 1..``n_harmonics`` (default: the parameter file's TVMS count) of a
    stage's mesh frequency anywhere in the operating range of ``traction_speeds``
    [m/min] (nominal cutting conditions), and whose strain energy that stage's meshes
    hold at least ``min_mesh_energy`` of (a mode the meshes do not strain is not driven
    by them: Velex & Berthe's strain-energy criterion for critical tooth-load modes).

    The default band is ISO 6336-1:2019's main resonance range, 6.5.3 (N_S = 0.85 to
    1.15). Motor speeds come from the operating point of each traction speed
    (``excitation.prepare``).
    """
    import warp_scsg as ws

    from .excitation import prepare

    p = model.params
    nh = p.mesh.n_harmonics if n_harmonics is None else int(n_harmonics)
    v = np.asarray(traction_speeds, float)
    inp = ws.InstanceInputs.nominal(p, len(v)).broadcast(len(v)).replace(traction_speed=v)
    fm = prepare(model, inp).mesh_freq.T  # (4 stages, len(v))
    lo, hi = fm.min(axis=1), fm.max(axis=1)
    md = drivetrain_modes(model)
    s = strain_energy_fractions(model, md)
    stage_of = np.full(model.n_elements, -1)
    for m in model.meshes:
        stage_of[m.element] = m.stage
    share = np.array([s[stage_of == st].sum(axis=0) for st in range(4)])  # (4, 69)
    idx, exc, energy = [], [], []
    for r in np.setdiff1d(np.arange(len(md.frequencies)), md.rigid):
        f = md.frequencies[r]
        hits = tuple(
            (st, ell)
            for st in range(4)
            for ell in range(1, nh + 1)
            if band[0] * ell * lo[st] <= f <= band[1] * ell * hi[st]
            and share[st, r] >= min_mesh_energy
        )
        if hits:
            idx.append(int(r))
            exc.append(hits)
            energy.append(max(share[st, r] for st, _ in hits))
    ii = np.asarray(idx, int)
    return MeshExcitedModes(
        ii, md.frequencies[ii], tuple(exc), np.asarray(energy), np.stack([lo, hi], axis=1)
    )


def _rk4_reach(angle: float) -> float:
    """Radius of RK4's stability region along ``exp(i angle)`` (pi/2 <= angle <= pi) [-]."""
    d = np.exp(1j * angle)

    def stable(r: float) -> bool:
        z = r * d
        return abs(1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24) <= 1.0 + 1e-12

    lo, hi = 0.0, 3.0  # the region lies inside |z| < 3 on these rays
    while not stable(lo + 1e-9) or stable(hi):  # pragma: no cover - guard only
        hi += 1.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return lo


def max_stable_dt(model: Model, stiffness_scale: float = 1.0) -> float:
    """Largest RK4 step [s] inside the stability region of every damped mode.

    Uses the TVMS peak stiffness (times ``stiffness_scale``, the largest per-instance
    stiffness scale of a study) with the element dampers: each eigenvalue lambda of
    the damped system must satisfy ``|lambda dt| <= r(arg lambda)``, RK4's reach along
    its direction, taken no larger than the imaginary-axis reach 2 sqrt(2) (light
    damping reaches slightly further, heavy damping less far). 10 % margin.
    """
    k = model.element_stiffness().copy()
    for m in model.meshes:
        k[m.element] = m.k_mean + np.sum(np.hypot(m.k_sin, m.k_cos))
    K = model.mean_stiffness_matrix(k) * stiffness_scale
    n = K.shape[0]
    A = np.zeros((2 * n, 2 * n))
    A[:n, n:] = np.eye(n)
    A[n:, :n] = -K / model.mass[:, None]
    A[n:, n:] = -model.damping_matrix() / model.mass[:, None]
    lam = np.linalg.eigvals(A)
    lam = lam[np.abs(lam) > 2 * math.pi * 1e-3]
    dt = math.inf
    for lj in lam:
        reach = RK4_STABILITY_IMAG
        if -lj.real > 0.25 * abs(lj):  # below zeta = 0.25 RK4 reaches beyond 2 sqrt(2)
            ang = math.atan2(abs(lj.imag), lj.real)  # in [pi/2, pi] for a stable mode
            reach = min(_rk4_reach(ang), reach)
        dt = min(dt, reach / abs(lj))
    return 0.9 * dt


def planetary_stage_modes(
    *,
    n_planets: int,
    m_c: float,
    m_r: float,
    m_s: float,
    m_p: float,
    J_c: float,
    J_r: float,
    J_s: float,
    J_p: float,
    k_sp: float,
    k_rp: float,
    k_p: float,
    k_c: float,
    k_r: float,
    k_s: float,
    k_cu: float,
    k_ru: float,
    k_su: float,
    alpha_s: float,
    alpha_r: float,
) -> Modes:
    """Modes of one planetary stage (Lin & Parker 1999 lumped model).

    Masses [kg]; J_j = I_j / r_j^2 [kg]; stiffnesses [N/m] (torsional in u = r theta);
    pressure angles [rad]. DOF order: carrier, ring, sun (x, y, u), planets (zeta, eta, u).
    """
    n = 9 + 3 * n_planets
    M = np.array([m_c, m_c, J_c, m_r, m_r, J_r, m_s, m_s, J_s] + [m_p, m_p, J_p] * n_planets)
    K = np.zeros((n, n))

    def spring(terms: dict[int, float], k: float) -> None:
        g = np.zeros(n)
        for i, v in terms.items():
            g[i] += v
        K[:] += k * np.outer(g, g)

    for j, (kx, ku) in enumerate(((k_c, k_cu), (k_r, k_ru), (k_s, k_su))):
        spring({3 * j: 1.0}, kx)
        spring({3 * j + 1: 1.0}, kx)
        if ku > 0:
            spring({3 * j + 2: 1.0}, ku)
    for p in range(n_planets):
        psi = 2 * math.pi * p / n_planets
        b = 9 + 3 * p
        lp = lin_parker_terms(0, 3, 6, b, psi, alpha_s, alpha_r)
        spring(lp["sun_mesh"], k_sp)
        spring(lp["ring_mesh"], k_rp)
        spring(lp["bearing_zeta"], k_p)
        spring(lp["bearing_eta"], k_p)
    return _modes(K, M)
