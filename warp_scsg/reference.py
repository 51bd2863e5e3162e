"""The fp64 NumPy reference: right-hand side, fixed-step RK4 and in-loop statistics.

This is the truth every faster path is checked against. It knows nothing of Warp.
It is vectorised over instances (the "NumPy RK4" of the benchmarks) and computes
exactly the statistics the Warp kernel accumulates (docs/contracts.md).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .assembly import N_DOF, N_MESH, RO_U, Model, dof
from .excitation import (
    N_STATE,
    STATE_CURRENT,
    STATE_SPEED,
    STATE_V,
    STATE_W,
    W_DOFS,
    Prepared,
    element_stiffness_instances,
)
from .motor import MotorModel
from .pitch import pitch_excitation, pitch_layout

__all__ = [
    "ReferenceSystem",
    "RK4_TABLEAU",
    "run_reference",
    "STATUS_OK",
    "STATUS_NONFINITE",
    "STATUS_DIVERGED",
]

STATUS_OK, STATUS_NONFINITE, STATUS_DIVERGED = 0, 1, 2

#: Classical RK4 Butcher tableau (c, A, b), the data both integrators follow.
RK4_TABLEAU = {
    "c": (0.0, 0.5, 0.5, 1.0),
    "a": ((), (0.5,), (0.0, 0.5), (0.0, 0.0, 1.0)),
    "b": (1.0 / 6.0, 1.0 / 3.0, 1.0 / 3.0, 1.0 / 6.0),
}


@dataclass
class RhsOut:
    dy: np.ndarray  #: (n, 141)
    mesh_force: np.ndarray  #: (n, 22) [N]
    deflection_max: np.ndarray  #: (n,) largest |delta| over the meshes [m]
    torque_em: np.ndarray  #: (n,) [N m]
    torque_drum: np.ndarray  #: (n,) [N m]


def mesh_contact_force(
    k: np.ndarray, c: np.ndarray, d: np.ndarray, dd: np.ndarray, backlash: np.ndarray
) -> np.ndarray:
    """Mesh force of the piecewise-linear contact law with backlash [N].

    ``d`` [m] is the deflection along the line of action (STE included; 0: the drive
    flanks just touch), ``dd`` [m/s] its rate, ``k`` [N/m] and ``c`` [N s/m] the mesh
    stiffness and damping, ``backlash`` [m] the normal backlash j_bn; broadcast shapes.
    Drive-flank contact for d > 0, free flight for -j_bn <= d <= 0, back-flank contact
    for d < -j_bn (Kahraman & Singh 1990, J. Sound Vib. 142(1)). The damper acts only
    in contact, and a flank pushes but never pulls: the force is clipped at 0 on the
    side of its flank, so a separating mesh whose damper would pull leaves contact at
    F = 0. With j_bn = 0 and no pull this is the linear law k d + c dd.
    """
    drive = np.maximum(k * d + c * dd, 0.0)
    back = np.minimum(k * (d + backlash) + c * dd, 0.0)
    return np.where(d > 0.0, drive, np.where(d < -backlash, back, 0.0))


def support_clearance_force(
    k: np.ndarray, c: np.ndarray, d: np.ndarray, dd: np.ndarray, clearance: np.ndarray
) -> np.ndarray:
    """Force of a bearing with radial clearance, a symmetric dead band [N].

    ``d`` [m] is the bearing deflection along the element (pin error included), ``dd``
    [m/s] its rate, ``k`` [N/m] and ``c`` [N s/m] the bearing stiffness and damping,
    ``clearance`` [m] the total radial play (> 0); broadcast shapes. With h = clearance/2:
    contact on one side for d > h, ``k (d - h) + c dd``; no contact for |d| <= h, no
    force; contact on the other side for d < -h, ``k (d + h) + c dd`` (the clearance
    nonlinearity of Kahraman & Singh 1991, J. Sound Vib. 146(1)). As in
    :func:`mesh_contact_force` the damper acts only in contact and a race pushes but never
    pulls: the force is clipped at 0 on the side of its contact.
    """
    h = 0.5 * clearance
    fd = c * dd
    pos = np.maximum(k * (d - h) + fd, 0.0)
    neg = np.minimum(k * (d + h) + fd, 0.0)
    return np.where(d > h, pos, np.where(d < -h, neg, 0.0))


class ReferenceSystem:
    """Right-hand side of the coupled system for a batch of prepared instances (fp64)."""

    def __init__(self, model: Model, prep: Prepared):
        self.model = model
        self.prep = prep
        self.G = model.G
        self.k_el = element_stiffness_instances(model, prep)  # (n, n_el)
        self.c_el = model.element_damping()[None, :]
        self.mesh_el = np.array([m.element for m in model.meshes])
        self.backlash = np.array([m.backlash for m in model.meshes])[None, :]  # (1, 22)
        self.k_mean = np.array([m.k_mean for m in model.meshes])
        self.k_sin = np.array([m.k_sin for m in model.meshes])  # (22, TVMS harmonics)
        self.k_cos = np.array([m.k_cos for m in model.meshes])
        self.n_k = self.k_sin.shape[1]
        self.n_e = prep.e_sin.shape[2]  # STE harmonics
        self.stage = np.array([m.stage for m in model.meshes])
        self.channels = np.array([m.channels for m in model.meshes])  # (22, 2)
        self.pin_el = model.pin_elements.reshape(-1)
        # bearings with a radial clearance (none: every support linear)
        self.cl_el = np.array([i for i, e in enumerate(model.elements) if e.clearance > 0], int)
        self.clearance = np.array([model.elements[i].clearance for i in self.cl_el])[None, :]
        self.inv_mass = 1.0 / model.mass
        self.phi = model.phi_rigid
        self.r_ro = model.radius["ro"]
        self.r_c4 = model.radius["c4"]
        self.c4u = dof("c4", 2)
        motor = MotorModel(model.params.motor)
        self.motor = motor
        self.B_inv = np.linalg.inv(motor.B())
        self.n_picks = model.params.drum.picks_per_line * model.params.drum.n_lines
        self.pitch = pitch_layout(model)

    def rhs(self, t: float, y: np.ndarray) -> RhsOut:
        """Derivative of the state at time t [s]; y shape (n, 141)."""
        pr = self.prep
        n = y.shape[0]
        w = np.zeros((n, N_DOF))
        v = np.zeros((n, N_DOF))
        w[:, W_DOFS] = y[:, STATE_W]
        v[:, W_DOFS] = y[:, STATE_V]
        delta = w @ self.G.T
        ddelta = v @ self.G.T
        k = self.k_el.copy()
        # --- meshes: TVMS and STE
        theta = 2 * math.pi * np.mod(pr.mesh_freq * t, 1.0)  # (n, 4)
        th = theta[:, self.stage]  # (n, 22)
        om = 2 * math.pi * pr.mesh_freq[:, self.stage]  # (n, 22)
        ell = np.arange(1, max(self.n_k, self.n_e) + 1)
        s_l = np.sin(ell[None, None, :] * th[..., None])
        c_l = np.cos(ell[None, None, :] * th[..., None])
        nk, ne = self.n_k, self.n_e
        kvar = (self.k_sin[None] * s_l[..., :nk] + self.k_cos[None] * c_l[..., :nk]).sum(-1)
        k[:, self.mesh_el] = pr.k_scale * (self.k_mean[None] + pr.kh_scale * kvar)
        big_theta = 2 * math.pi * np.mod(pr.channel_freq * t, 1.0)  # (n, 11)
        Th = big_theta[:, self.channels]  # (n, 22, 2)
        Om = 2 * math.pi * pr.channel_freq[:, self.channels]
        # the rings' ovality: the second rotation order of the ring member
        s2, c2 = np.sin(2.0 * Th), np.cos(2.0 * Th)
        # every member's accumulated pitch deviation at its tooth in mesh
        e_p, de_p = pitch_excitation(self.pitch, pr.pitch_table, Th, Om)
        e = (
            pr.e0
            + (pr.e_sin * s_l[..., :ne] + pr.e_cos * c_l[..., :ne]).sum(-1)
            + (pr.r_sin * np.sin(Th) + pr.r_cos * np.cos(Th)).sum(-1)
            + (pr.o_sin * s2 + pr.o_cos * c2).sum(-1)
            + e_p
        )
        de = (
            (
                ell[None, None, :ne]
                * om[..., None]
                * (pr.e_sin * c_l[..., :ne] - pr.e_cos * s_l[..., :ne])
            ).sum(-1)
            + (Om * (pr.r_sin * np.cos(Th) - pr.r_cos * np.sin(Th))).sum(-1)
            + (2.0 * Om * (pr.o_sin * c2 - pr.o_cos * s2)).sum(-1)
            + de_p
        )
        delta[:, self.mesh_el] += e
        ddelta[:, self.mesh_el] += de
        delta[:, self.pin_el] += pr.pin_offset.reshape(n, -1)
        F = k * delta + self.c_el * ddelta
        if self.cl_el.size:
            cl = self.cl_el
            F[:, cl] = support_clearance_force(
                k[:, cl], self.c_el[:, cl], delta[:, cl], ddelta[:, cl], self.clearance
            )
        d_mesh = delta[:, self.mesh_el]
        F[:, self.mesh_el] = mesh_contact_force(
            k[:, self.mesh_el],
            self.c_el[:, self.mesh_el],
            d_mesh,
            ddelta[:, self.mesh_el],
            self.backlash,
        )
        # --- external torques
        cur = y[:, STATE_CURRENT]
        omega = pr.omega0 + y[:, STATE_SPEED]
        te = self.motor.torque(cur)
        phi_d = 2 * math.pi * np.mod(pr.channel_freq[:, 10] * t, 1.0)
        h = np.arange(1, pr.drum_a.shape[1] + 1)
        arg = h[None, :] * self.n_picks * phi_d[:, None]
        td = pr.drum_mean * (1.0 + (pr.drum_a * np.cos(arg) + pr.drum_b * np.sin(arg)).sum(-1))
        f = -F @ self.G
        f[:, RO_U] += te / self.r_ro
        f[:, self.c4u] -= td / self.r_c4
        a = f * self.inv_mass[None, :]
        a_w = a - self.phi[None, :] * a[:, RO_U][:, None]
        dy = np.empty((n, N_STATE))
        dy[:, STATE_W] = y[:, STATE_V]
        dy[:, STATE_V] = a_w[:, W_DOFS]
        dy[:, STATE_SPEED] = a[:, RO_U] / self.r_ro
        dy[:, STATE_CURRENT] = self.motor.derivative(cur, omega, pr.voltage_scale)
        return RhsOut(dy, F[:, self.mesh_el], np.max(np.abs(d_mesh), axis=1), te, td)


class StatsAccumulator:
    """Window statistics, step by step; the same algorithm as the Warp kernel."""

    def __init__(self, n: int, prep: Prepared):
        self.n = n
        self.prep = prep
        self.count = np.zeros(n)
        self.f_max = np.full((n, N_MESH), -np.inf)
        self.f_min = np.full((n, N_MESH), np.inf)
        self.f_sum = np.zeros((n, N_MESH))
        self.f_sq = np.zeros((n, N_MESH))
        self.separated = np.zeros((n, N_MESH))  # steps out of drive-flank contact
        self.impacts = np.zeros((n, N_MESH))  # back-flank contact onsets
        self.in_back = np.zeros((n, N_MESH), dtype=bool)
        self.i_sq = np.zeros(n)
        self.te_sum = np.zeros(n)
        self.te_sq = np.zeros(n)
        self.te_min = np.full(n, np.inf)
        self.te_max = np.full(n, -np.inf)
        self.speed_sum = np.zeros(n)
        self.td_sum = np.zeros(n)
        # LSC: stage (2) x type (sp, rp)
        self.cycle = np.full((n, 2), -1, dtype=np.int64)
        self.cyc_max = np.full((n, 2, 2, 4), -np.inf)
        self.H = np.zeros((n, 2, 2))
        self.Hsum = np.zeros((n, 2, 2))
        self.hsum = np.zeros((n, 2, 2, 4))
        self.ncyc = np.zeros((n, 2))
        self._started = np.zeros((n, 2), dtype=bool)

    def add(self, active: np.ndarray, t: float, step: int, y: np.ndarray, out: RhsOut) -> None:
        a = active
        F = out.mesh_force
        self.count[a] += 1
        self.f_max[a] = np.maximum(self.f_max[a], F[a])
        self.f_min[a] = np.minimum(self.f_min[a], F[a])
        self.f_sum[a] += F[a]
        self.f_sq[a] += F[a] ** 2
        # out of drive-flank contact: no drive force (free flight, back flank, or a
        # separating mesh whose damper would pull); a back-flank impact: the onset of a
        # negative (back-flank) force
        self.separated[a] += F[a] <= 0.0
        back = F < 0.0
        self.impacts[a] += back[a] & ~self.in_back[a]
        self.in_back[a] = back[a]
        cur = y[:, STATE_CURRENT]
        self.i_sq[a] += (cur[a, 0] ** 2 + cur[a, 1] ** 2) / 3.0
        te = out.torque_em
        self.te_sum[a] += te[a]
        self.te_sq[a] += te[a] ** 2
        self.te_min[a] = np.minimum(self.te_min[a], te[a])
        self.te_max[a] = np.maximum(self.te_max[a], te[a])
        self.speed_sum[a] += self.prep.omega0[a] + y[a, STATE_SPEED]
        self.td_sum[a] += out.torque_drum[a]
        # mesh-cycle maxima for eq. 29
        fpl = _planet_forces(F)
        for st in range(2):
            cyc = np.floor(self.prep.mesh_freq[:, 2 + st] * t).astype(np.int64)
            new = a & (cyc != self.cycle[:, st])
            done = new & (self.cycle[:, st] >= 0) & self._started[:, st]
            if np.any(done):
                m = self.cyc_max[done, st]  # (k, 2, 4)
                h = 4.0 * m / m.sum(-1, keepdims=True)
                hm = h.max(-1)
                self.H[done, st] = np.maximum(self.H[done, st], hm)
                self.Hsum[done, st] += hm
                self.hsum[done, st] += h
                self.ncyc[done, st] += 1
            # a cycle counts only if the window saw its start
            self._started[new, st] = self.cycle[new, st] >= 0
            self.cycle[new, st] = cyc[new]
            self.cyc_max[new, st] = fpl[new, st]
            keep = a & ~new
            self.cyc_max[keep, st] = np.maximum(self.cyc_max[keep, st], fpl[keep, st])

    def finish(self, nominal_force: np.ndarray) -> dict[str, np.ndarray]:
        return final_statistics(
            count=self.count,
            f_max=self.f_max,
            f_min=self.f_min,
            f_sum=self.f_sum,
            f_sq=self.f_sq,
            separated=self.separated,
            impacts=self.impacts,
            i_sq=self.i_sq,
            te_sum=self.te_sum,
            te_sq=self.te_sq,
            te_min=self.te_min,
            te_max=self.te_max,
            speed_sum=self.speed_sum,
            td_sum=self.td_sum,
            H=self.H,
            Hsum=self.Hsum,
            hsum=self.hsum,
            ncyc=self.ncyc,
            nominal_force=nominal_force,
        )


def final_statistics(
    *,
    count: np.ndarray,
    f_max: np.ndarray,
    f_min: np.ndarray,
    f_sum: np.ndarray,
    f_sq: np.ndarray,
    separated: np.ndarray,
    impacts: np.ndarray,
    i_sq: np.ndarray,
    te_sum: np.ndarray,
    te_sq: np.ndarray,
    te_min: np.ndarray,
    te_max: np.ndarray,
    speed_sum: np.ndarray,
    td_sum: np.ndarray,
    H: np.ndarray,
    Hsum: np.ndarray,
    hsum: np.ndarray,
    ncyc: np.ndarray,
    nominal_force: np.ndarray,
) -> dict[str, np.ndarray]:
    """The ``stats`` of docs/contracts.md from window sums, for every integrator.

    Shapes: count, i_sq, te_*, speed_sum, td_sum (n,); f_*, separated (steps out of
    drive-flank contact, F <= 0), impacts (onsets of back-flank contact, F < 0) (n, 22); H, Hsum
    (n, stage, type sp/rp); hsum (n, stage, type, planet); ncyc (n, stage).
    """
    c = np.maximum(count, 1)
    nc = np.maximum(ncyc, 1)[..., None]
    te_mean = te_sum / c
    return {
        "H_sp": H[:, :, 0].copy(),
        "H_rp": H[:, :, 1].copy(),
        "H_sp_mean": Hsum[:, :, 0] / nc[..., 0],
        "H_rp_mean": Hsum[:, :, 1] / nc[..., 0],
        "h_sp_planet": hsum[:, :, 0] / nc,
        "h_rp_planet": hsum[:, :, 1] / nc,
        "n_cycles": ncyc.astype(np.int64),
        "mesh_force_max": f_max,
        "mesh_force_min": f_min,
        "mesh_force_mean": f_sum / c[:, None],
        "mesh_force_rms": np.sqrt(np.maximum(f_sq / c[:, None], 0.0)),
        "mesh_separation_fraction": separated / c[:, None],
        "mesh_back_impacts": np.rint(impacts).astype(np.int64),
        "dynamic_factor": np.divide(
            f_max, nominal_force, out=np.full(f_max.shape, np.nan), where=nominal_force != 0
        ),
        "stator_current_rms": np.sqrt(i_sq / c),
        "torque_em_mean": te_mean,
        "torque_em_std": np.sqrt(np.maximum(te_sq / c - te_mean**2, 0.0)),
        "torque_em_ripple": te_max - te_min,
        "rotor_speed_mean": speed_sum / c,
        "drum_torque_mean": td_sum / c,
    }


def _planet_forces(F: np.ndarray) -> np.ndarray:
    """(n, 22) mesh forces -> (n, stage 2, type 2 (sp, rp), planet 4)."""
    return F[:, 6:].reshape(F.shape[0], 2, 2, 4)


def run_reference(
    model: Model,
    prep: Prepared,
    *,
    dt: float,
    n_steps: int,
    window_step: int,
    history_instances: np.ndarray | None = None,
    history_every: int = 0,
    progress: Callable[[int, int], None] | None = None,
    divergence: float | None = None,
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray] | None, np.ndarray | None, np.ndarray]:
    """Fixed-step RK4 of every prepared instance in fp64.

    Returns ``(stats, histories, history_time, final_state)``.
    """
    sys = ReferenceSystem(model, prep)
    n = prep.n
    y = prep.y0.copy()
    status = np.zeros(n, dtype=np.int32)
    fail_step = np.full(n, -1, dtype=np.int64)
    acc = StatsAccumulator(n, prep)
    bound = model.params.simulation.divergence_deflection if divergence is None else divergence
    tab = RK4_TABLEAU
    hist_rows: list[np.ndarray] = []
    hist_t: list[float] = []
    hidx = np.asarray(history_instances if history_instances is not None else [], dtype=int)
    for step in range(n_steps):
        t = step * dt
        o1 = sys.rhs(t, y)
        ok = status == 0
        bad_nf = ok & ~np.all(np.isfinite(y), axis=1)
        bad_div = (
            ok
            & ~bad_nf
            & ((o1.deflection_max > bound) | (np.abs(y[:, STATE_SPEED]) > 0.5 * prep.omega0))
        )
        status[bad_nf] = STATUS_NONFINITE
        status[bad_div] = STATUS_DIVERGED
        fail_step[bad_nf | bad_div] = step
        ok = status == 0
        if step >= window_step:
            acc.add(ok, t, step, y, o1)
        if history_every and len(hidx) and step % history_every == 0:
            hist_rows.append(_history_row(y[hidx], o1, hidx))
            hist_t.append(t)
        ks = [o1.dy]
        for s in range(1, 4):
            ys = y + dt * sum(
                a_ij * k_j for a_ij, k_j in zip(tab["a"][s], ks, strict=False) if a_ij
            )
            ks.append(sys.rhs(t + tab["c"][s] * dt, ys).dy)
        y_new = y + dt * sum(b * k for b, k in zip(tab["b"], ks, strict=True))
        y = np.where(ok[:, None], y_new, y)
        if progress is not None and (step % 1000 == 0 or step == n_steps - 1):
            progress(step + 1, n_steps)
    stats = acc.finish(prep.nominal_force)
    stats["status"] = status
    stats["fail_step"] = fail_step
    hist = None
    ht = None
    if hist_rows:
        ht = np.array(hist_t)
        hist = _histories_from_rows(np.stack(hist_rows, axis=1), ht, model, prep, hidx)
    return stats, hist, ht, y


def _history_row(y: np.ndarray, out: RhsOut, hidx: np.ndarray) -> np.ndarray:
    """One history record per requested instance: state, mesh forces, T_e, T_d."""
    return np.concatenate(
        [y, out.mesh_force[hidx], out.torque_em[hidx, None], out.torque_drum[hidx, None]], axis=1
    )


HISTORY_WIDTH = N_STATE + N_MESH + 2


#: DOF -> its column among the integrated deflections (STATE_W holds W_DOFS in order)
_W_COLUMN = {int(d): j for j, d in enumerate(W_DOFS)}


def _histories_from_rows(
    rows: np.ndarray, t: np.ndarray, model: Model, prep: Prepared, hidx: np.ndarray
) -> dict[str, np.ndarray]:
    """Turn raw records (k, T, 163) into the named channels of docs/contracts.md."""
    y = rows[..., :N_STATE]
    w = y[..., STATE_W]  # the integrated DOFs, W_DOFS (every one but the rotor's rotation)
    out: dict[str, np.ndarray] = {}
    for s in (3, 4):
        for body in ("s", "r", "c"):
            for axis in (0, 1):
                out[f"{'xy'[axis]}_{body}{s}"] = w[..., _W_COLUMN[dof(f"{body}{s}", axis)]]
    out["mesh_force"] = rows[..., N_STATE : N_STATE + N_MESH]
    out["torque_em"] = rows[..., N_STATE + N_MESH]
    out["torque_drum"] = rows[..., N_STATE + N_MESH + 1]
    out["rotor_speed"] = prep.omega0[hidx][:, None] + y[..., STATE_SPEED]
    i_d = y[..., STATE_CURRENT][..., 0]
    i_q = y[..., STATE_CURRENT][..., 1]
    th = 2 * math.pi * model.params.motor.supply_frequency * t[None, :]
    k = math.sqrt(2.0 / 3.0)
    for name, shift in (("i_a", 0.0), ("i_b", -2 * math.pi / 3), ("i_c", 2 * math.pi / 3)):
        out[name] = k * (i_d * np.cos(th + shift) - i_q * np.sin(th + shift))
    return out


def solve_ivp_reference(
    model: Model,
    prep: Prepared,
    t_end: float,
    *,
    method: str = "DOP853",
    rtol: float = 1e-10,
    atol_scale: float = 1e-10,
) -> np.ndarray:
    """Final states (n, 141) at ``t_end`` [s] from SciPy's adaptive ``solve_ivp``.

    The paper's own method (MATLAB's variable-step Runge-Kutta) in its tight-tolerance
    form: an independent check of the fixed-step integrators. ``atol`` is scaled per
    state by the magnitude of the initial state.
    """
    from scipy.integrate import solve_ivp

    out = np.empty_like(prep.y0)
    for i in range(prep.n):
        sub = _take_prepared(prep, i)
        sys = ReferenceSystem(model, sub)
        y0 = prep.y0[i]
        atol = atol_scale * np.maximum(np.abs(y0), 1e-6)

        def f(t: float, y: np.ndarray, sys: ReferenceSystem = sys) -> np.ndarray:
            return sys.rhs(t, y[None, :]).dy[0]

        sol = solve_ivp(f, (0.0, t_end), y0, method=method, rtol=rtol, atol=atol)
        if not sol.success:
            raise RuntimeError(f"solve_ivp failed for instance {i}: {sol.message}")
        out[i] = sol.y[:, -1]
    return out


def _take_prepared(prep: Prepared, i: int) -> Prepared:
    import dataclasses

    kw = {}
    for f in dataclasses.fields(prep):
        v = getattr(prep, f.name)
        kw[f.name] = 1 if f.name == "n" else v[i : i + 1]
    return Prepared(**kw)
