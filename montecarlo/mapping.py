"""Tolerances -> per-instance model inputs (``warp_scsg.InstanceInputs``).

What a gear engineer specifies (ISO 1328-1 grades per gear, carrier pin
position tolerances, stiffness scatter) becomes distributions of the model's
inputs. Every random scalar is the inverse-CDF transform of one coordinate of
the unit hypercube (:mod:`.distributions`), so the same mapping serves every
sampling method. The mapping and hand-worked numbers are in
``docs/tolerances.md``; in short (``c`` = ``tolerances.coverage``, default 3;
tolerances of gears a and b of a mesh; all values converted from um to m):

* **STE mean** of each mesh: ``e0 = e0_paper * s_pair / s(reference_grade)``,
  ``s_pair = sqrt((s_a^2 + s_b^2) / 2)`` (``s`` the ISO grade factor): the paper's
  accuracy-class mean scaled with the grade; not drawn. Single pitch deviations
  ``f_p`` change from tooth to tooth and average out over a revolution, so they are
  no constant offset (docs/tolerances.md says what of them the model carries).
* **Planet tooth thickness** (``[tolerances.tooth_thickness]``): each planet's
  deviation ``ds`` of the normal tooth thickness from the band centre, normal (sd
  ``T_sn / (2c)``), truncated normal or uniform on ``+-T_sn / 2``. Both flanks of the
  planet move out by ``ds / 2`` along the arc, ``ds cos(alpha) / 2`` along the line
  of action, so the planet's sun mesh and ring mesh both gain that STE offset
  (interference): the two offsets of a planet are one draw.
* **STE harmonics** (mesh frequency, l = 1..H, H the parameter file's STE harmonics,
  the length of ``[ste] harmonic_ratio``): each gear flank that takes
  part in a mesh carries a profile deviation of total ``F_a ~ |N(0,
  (F_aT/c)^2)|``; its STE contribution is ``(F_a / 2) w_l sin(l theta +
  phi_l)`` with ``phi_l`` uniform and ``w_l`` the parameter file's harmonic
  ratios normalised to ``w_1 = 1``. A mesh's harmonic is the phasor sum of
  its two flanks. A sun (ring) drives all its planets with the same flank, so
  its phasor is shared by its four meshes; planets and idlers mesh with
  opposite flanks on their two sides, so those are independent.
* **Run-out** of each member: eccentricity ``e`` Rayleigh with ``P(e <=
  F_rT / 2)`` equal to the two-sided normal coverage of ``c`` (0.9973 for c
  = 3), angular position uniform; the eccentricity's component along the line
  of action has amplitude ``e``.
* **Ring ovality** (``[tolerances.ovality]``): each ring's second-order radial
  deviation ``A cos 2(phi - phase)``, ``A`` Rayleigh with ``P(2A <= T)`` at the coverage
  (``T`` the given bound, or the ring's ``F_rT``), the phase uniform.
* **Pitch content** (``[tolerances.pitch]``): each member's accumulated pitch
  deviation tooth by tooth (``pitch_deviation``), the closed sum of independent normal
  single pitch deviations (sd ``f_p / c``, ``f_p`` the member's ``f_pT`` or a given
  bound, lowered where need be so that their sum stays inside ``F_pT`` at the
  coverage), z draws per meshing flank (planets and idlers have two).
* **Pin position errors** per planet, tangential and radial, from
  ``[tolerances.pin_error]``: normal (sd = T/c), truncated normal (cut at +-T)
  or uniform on [-T, T].
* **Directly varied inputs** (``[vary.<name>]``): the stated distribution,
  one draw per instance, or one per mesh for ``mesh_*`` scales.

Sweep values (traction speed, coal hardness) are set per sweep point.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from warp_scsg import iso1328
from warp_scsg.excitation import pitch_flank_count

from .distributions import Distribution, ppf_columns
from .names import MEMBER_NAMES, MESH_MEMBERS, MESH_NAMES, MESH_STAGE, N_MESH
from .study import VARY_QUANTITIES, Study

__all__ = [
    "GearGeometry",
    "Factor",
    "Block",
    "MappingPlan",
    "gear_geometry",
    "member_tolerances",
    "mesh_pressure_angles",
    "flanks",
    "runout_sigma",
    "pitch_order_sd",
    "build_plan",
    "thickness_tolerances",
    "INPUT_FIELDS",
]

#: Fields of ``InstanceInputs`` in the order of docs/contracts.md.
INPUT_FIELDS: tuple[str, ...] = (
    "traction_speed",
    "coal_hardness",
    "cutting_impedance",
    "supply_voltage_scale",
    "mesh_stiffness_scale",
    "mesh_harmonic_scale",
    "ste_mean",
    "ste_harmonic_amplitude",
    "ste_harmonic_phase",
    "runout_amplitude",
    "runout_phase",
    "pin_error_tangential",
    "pin_error_radial",
    "bearing_stiffness_scale",
    "ring_ovality_amplitude",
    "ring_ovality_phase",
    "pitch2_amplitude",
    "pitch2_phase",
    "pitch_deviation",
)

UM = 1e-6  # m per um


# ------------------------------------------------------------------ geometry
@dataclass(frozen=True)
class GearGeometry:
    """One gear member: teeth, normal module [mm], reference diameter [mm], face width [mm]."""

    name: str
    z: int
    m_mm: float
    d_mm: float
    b_mm: float
    internal: bool


def gear_geometry(params: Any) -> tuple[GearGeometry, ...]:
    """Geometry of the 20 members (``MEMBER_NAMES`` order) from a ``GearboxParams``.

    Spur gears: d = m z. Face widths: the parallel stage's (G1-G3 stage 1,
    G4-G8 stage 2) and the planetary stage's.
    """
    par = params.parallel
    pl = params.planetary
    out: list[GearGeometry] = []
    for i in range(8):
        b = par.face_width_mm[0 if i < 3 else 1]
        z, m = int(par.teeth[i]), float(par.module_mm[i])
        out.append(GearGeometry(f"G{i + 1}", z, m, m * z, float(b), False))
    for st in range(2):
        m = float(pl.module_mm[st])
        b = float(pl.face_width_mm[st])
        zs, zp, zr = int(pl.teeth_sun[st]), int(pl.teeth_planet[st]), int(pl.teeth_ring[st])
        out.append(GearGeometry(f"s{st + 3}", zs, m, m * zs, b, False))
        for n in range(4):
            out.append(GearGeometry(f"p{st + 3}_{n + 1}", zp, m, m * zp, b, False))
        out.append(GearGeometry(f"r{st + 3}", zr, m, m * zr, b, True))
    assert tuple(g.name for g in out) == MEMBER_NAMES
    return tuple(out)


def mesh_pressure_angles(params: Any) -> np.ndarray:
    """Transverse pressure angle of each mesh [rad], shape (22,)."""
    a_par = math.radians(params.parallel.pressure_angle_deg)
    a_pl = math.radians(params.planetary.pressure_angle_deg)
    return np.array([a_par if s <= 2 else a_pl for s in MESH_STAGE])


def member_tolerances(params: Any, grades: Sequence[int]) -> tuple[iso1328.GearTolerances, ...]:
    """ISO 1328-1:2013 tolerances of the 20 members at the given grades."""
    geo = gear_geometry(params)
    return tuple(
        iso1328.tolerances(g.z, g.m_mm, grade, b_mm=g.b_mm, d_mm=g.d_mm)
        for g, grade in zip(geo, grades, strict=True)
    )


def flanks() -> tuple[tuple[str, tuple[int, ...]], ...]:
    """Gear flanks that take part in meshes: (label, meshes it acts in).

    A sun or ring flank acts in all four of its meshes; every other member
    meshes on one flank per mesh (idlers and planets are loaded on opposite
    flanks on their two sides).
    """
    out: list[tuple[str, tuple[int, ...]]] = []
    shared: dict[int, list[int]] = {}
    for m, (a, b) in enumerate(MESH_MEMBERS):
        for g in (a, b):
            name = MEMBER_NAMES[g]
            if name[0] in "sr" and name[1:] in ("3", "4"):
                shared.setdefault(g, []).append(m)
            else:
                out.append((f"{name}@{MESH_NAMES[m]}", (m,)))
    for g, meshes in shared.items():
        out.append((MEMBER_NAMES[g], tuple(meshes)))
    return tuple(out)


def runout_sigma(F_rT_um: float, coverage: float) -> float:
    """Rayleigh scale [um] so that P(e <= F_rT/2) equals the normal coverage of ``coverage``."""
    p = math.erf(coverage / math.sqrt(2.0))
    return (F_rT_um / 2.0) / math.sqrt(-2.0 * math.log1p(-p))


def pitch_order_sd(sd_m: float, z: int, order: int) -> float:
    """sd [m] of the cosine (and of the sine) amplitude of rotation order ``order`` of
    an accumulated pitch deviation whose ``z`` single pitch deviations are independent
    with sd ``sd_m`` [m], 1 <= order < z / 2.

    With ``F_k = f_1 + ... + f_k`` closed over the revolution, the discrete Fourier
    coefficient of order n is ``G_n / (1 - exp(-2 pi i n / z))`` (``G_n`` that of the
    single pitches, E|G_n|^2 = z sd^2), so the cosine and sine amplitudes of order n are
    each normal with variance ``sd^2 / (2 z sin^2(pi n / z))``: close to 1/n^2 for n
    well below z (a closed random walk).
    """
    if z < 3:
        raise ValueError(f"z must be >= 3 teeth, got {z}")
    if not 1 <= order < z / 2:
        raise ValueError(f"order must lie in [1, z/2) = [1, {z / 2:g}), got {order}")
    return sd_m / (math.sqrt(2.0 * z) * math.sin(math.pi * order / z))


@functools.cache
def kuiper_quantile(p: float) -> float:
    """The p-quantile of the range of a standard Brownian bridge (Kuiper's V, CDF
    ``1 - 2 sum_k (4 k^2 v^2 - 1) exp(-2 k^2 v^2)``): 2.179 at p = 0.9973."""
    if not 0.0 < p < 1.0:
        raise ValueError(f"p must lie in (0, 1), got {p}")

    def cdf(v: float) -> float:
        return 1.0 - 2.0 * sum(
            (4.0 * k * k * v * v - 1.0) * math.exp(-2.0 * k * k * v * v) for k in range(1, 60)
        )

    lo, hi = 0.3, 8.0
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if cdf(mid) < p else (lo, mid)
    return 0.5 * (lo + hi)


def single_pitch_sd(f_p_um: float, F_pT_um: float, z: int, coverage: float) -> float:
    """sd [um] of a member's independent single pitch deviations: ``f_p / coverage``
    (each pitch inside its tolerance at the coverage), lowered where need be so that the
    accumulated pitch deviation they sum to stays inside the total cumulative pitch
    tolerance ``F_pT`` at the same coverage. Its range over a revolution is that of a
    random walk closed on itself; the range of a Brownian bridge, ``sd sqrt(z) V``
    (:func:`kuiper_quantile`), bounds the discrete one from above, so a drawn gear meets
    both tolerances at least at the coverage."""
    p = math.erf(coverage / math.sqrt(2.0))
    return min(f_p_um / coverage, F_pT_um / (kuiper_quantile(p) * math.sqrt(z)))


def thickness_tolerances(
    params: Any, grades: Sequence[int], tolerance_um: tuple[float, float] | None
) -> np.ndarray:
    """Tooth thickness tolerance ``T_sn`` [m] of each planet, shape (2, 4): the stage's
    given ``tolerance_um``, or (None) ``2 tan(alpha_n) F_rT`` of the planet at its
    grade: a radial shift ``dr`` of the teeth changes the thickness measured at a fixed
    diameter by ``2 dr tan(alpha_n)``, so a thickness tolerance below that of the
    run-out ``F_rT`` cannot be held by a gear of that grade."""
    out = np.zeros((2, 4))
    if tolerance_um is not None:
        for st in range(2):
            out[st, :] = float(tolerance_um[st]) * UM
        return out
    tols = member_tolerances(params, grades)
    t = math.tan(math.radians(params.planetary.pressure_angle_deg))
    for st in range(2):
        for n in range(4):
            g = MEMBER_NAMES.index(f"p{st + 3}_{n + 1}")
            out[st, n] = 2.0 * t * tols[g].F_rT * UM
    return out


# ------------------------------------------------------------------- factors
@dataclass(frozen=True)
class Factor:
    """One coordinate of the unit hypercube: a name and a sensitivity group."""

    name: str
    group: str


@dataclass(frozen=True)
class Block:
    """A set of factors transformed by one distribution each into one input field.

    ``columns``: factor indices (into the plan's factor list; -1 for a fixed
    value); ``dists`` the distribution of each; ``kind`` tells :meth:`MappingPlan.transform` what
    to do with the values.
    """

    kind: str
    columns: tuple[int, ...]
    dists: tuple[Distribution, ...]
    target: str


def _deviation(kind: str, bound: float, coverage: float) -> Distribution:
    """A deviation centred on 0 within the tolerance ``+-bound`` [m]: "normal" (sd =
    bound / coverage), "truncnormal" (the same, cut at +-bound) or "uniform" on
    [-bound, bound]; a bound of 0 is the fixed value 0."""
    if bound == 0.0:
        return Distribution.make("fixed", value=0.0)
    if kind == "uniform":
        return Distribution.make("uniform", low=-bound, high=bound)
    if kind == "truncnormal":
        return Distribution.make(
            "truncnormal", mean=0.0, sd=bound / coverage, low=-bound, high=bound
        )
    return Distribution.make("normal", mean=0.0, sd=bound / coverage)


def _mesh_group(prefix: str, m: int) -> str:
    s = MESH_STAGE[m]
    return f"{prefix}_parallel" if s <= 2 else f"{prefix}_stage{s}"


def _member_group(prefix: str, g: int) -> str:
    name = MEMBER_NAMES[g]
    if name.startswith("G"):
        return f"{prefix}_parallel"
    if name.startswith("p"):
        return f"{prefix}_planets{name[1]}"
    return f"{prefix}_{name}"


@dataclass(frozen=True)
class MappingPlan:
    """Factors of a study and the transform from unit-hypercube rows to inputs.

    Built by :func:`build_plan`. ``factors`` depend on the study and on the parameter
    file's STE harmonic count (one profile phase per flank and harmonic); the
    distributions also on the gear geometry of the parameter file.
    """

    factors: tuple[Factor, ...]
    blocks: tuple[Block, ...]
    base: dict[str, np.ndarray]  #: base inputs, leading axis 1
    harmonic_weights: np.ndarray  #: (H,) w_l, w_1 = 1, H the STE harmonics
    flank_meshes: tuple[tuple[int, ...], ...]
    tolerances: tuple[iso1328.GearTolerances, ...] | None
    ste_mean_mu: np.ndarray | None  #: (22,) [m]
    #: (2, 4) planet tooth thickness tolerance T_sn [m] (None: not drawn)
    thickness_tolerance: np.ndarray | None = None
    #: (22,) [m] STE offset of each mesh per metre of its planet's thickness deviation
    thickness_gain: np.ndarray | None = None
    #: (member, flank, z) of each flank whose single pitch deviations the plan draws, in
    #: the order of their coordinates (z each; empty: no pitch content)
    pitch_flanks: tuple[tuple[int, int, int], ...] = ()

    @property
    def n_harmonics(self) -> int:
        """STE harmonics H of the inputs this plan makes (``[ste] harmonic_ratio``)."""
        return len(self.harmonic_weights)

    @property
    def n_factors(self) -> int:
        """Dimension D of the unit hypercube."""
        return len(self.factors)

    @property
    def groups(self) -> tuple[str, ...]:
        """Sensitivity groups in order of first appearance."""
        seen: dict[str, None] = {}
        for f in self.factors:
            seen.setdefault(f.group, None)
        return tuple(seen)

    def transform(
        self,
        U: np.ndarray,
        traction_speed: np.ndarray,
        coal_hardness: np.ndarray | None,
    ) -> dict[str, np.ndarray]:
        """Inputs for rows ``U`` (b, D) at the given sweep values (b,).

        Returns every ``InstanceInputs`` field with leading axis b (float64).
        ``coal_hardness`` None keeps the base (or varied) value.
        """
        U = np.asarray(U, dtype=np.float64)
        b = U.shape[0]
        if U.shape[1] != self.n_factors:
            raise ValueError(f"U has {U.shape[1]} columns, the plan {self.n_factors} factors")
        out = {k: np.array(np.broadcast_to(v, (b,) + v.shape[1:])) for k, v in self.base.items()}
        flank_amp: np.ndarray | None = None
        flank_phase: np.ndarray | None = None
        thickness: np.ndarray | None = None
        for blk in self.blocks:
            vals = ppf_columns(blk.dists, U, blk.columns)
            if blk.kind == "flank_amplitude":
                flank_amp = vals  # (b, n_flanks) [m], fundamental amplitude
            elif blk.kind == "flank_phase":
                flank_phase = vals.reshape(b, -1, self.n_harmonics)  # (b, n_flanks, H)
            elif blk.kind == "per_instance":
                out[blk.target] = vals[:, 0]
            elif blk.kind == "per_mesh":
                out[blk.target] = vals
            elif blk.kind in ("per_member", "per_ring"):
                out[blk.target] = vals
            elif blk.kind == "per_member_flank":
                out[blk.target] = vals.reshape(b, len(MEMBER_NAMES), 2)
            elif blk.kind == "per_planet":
                out[blk.target] = vals.reshape(b, 2, 4)
            elif blk.kind == "thickness":
                thickness = vals.reshape(b, 2, 4)
            elif blk.kind == "pitch_teeth":
                out[blk.target] = self.accumulated_pitch(vals)
            else:  # pragma: no cover
                raise AssertionError(blk.kind)
        if flank_amp is not None and flank_phase is not None:
            ph = np.zeros((b, N_MESH, self.n_harmonics), dtype=np.complex128)
            w = self.harmonic_weights
            for f, meshes in enumerate(self.flank_meshes):
                z = flank_amp[:, f, None] * w[None, :] * np.exp(1j * flank_phase[:, f, :])
                for m in meshes:
                    ph[:, m, :] += z
            out["ste_harmonic_amplitude"] = np.abs(ph)
            out["ste_harmonic_phase"] = np.mod(np.angle(ph), 2.0 * math.pi)
        if thickness is not None and self.thickness_gain is not None:
            # a planet's deviation offsets its sun mesh and its ring mesh alike
            ds = np.zeros((b, N_MESH))
            for st in range(2):
                for n in range(4):
                    for m in (6 + 8 * st + n, 10 + 8 * st + n):
                        ds[:, m] = thickness[:, st, n]
            out["ste_mean"] = out["ste_mean"] + ds * self.thickness_gain[None, :]
        out["traction_speed"] = np.asarray(traction_speed, dtype=np.float64).reshape(b)
        if coal_hardness is not None:
            out["coal_hardness"] = np.asarray(coal_hardness, dtype=np.float64).reshape(b)
        return out

    def accumulated_pitch(self, single: np.ndarray) -> np.ndarray:
        """The accumulated pitch deviation (b, 20, 2, Z) [m] of every drawn flank from
        its single pitch deviations ``single`` (b, sum of z) [m] in the order of
        ``pitch_flanks``: F_j = sum over i <= j of (f_i - mean f), the walk closed over
        the revolution (F_{z-1} = 0); Z the largest tooth count, teeth past z zero."""
        b = single.shape[0]
        z_max = max((z for _, _, z in self.pitch_flanks), default=1)
        out = np.zeros((b, len(MEMBER_NAMES), 2, z_max))
        at = 0
        for g, side, z in self.pitch_flanks:
            f = single[:, at : at + z]
            out[:, g, side, :z] = np.cumsum(f - f.mean(axis=1, keepdims=True), axis=1)
            at += z
        return out

    def describe(self) -> dict[str, Any]:
        """A JSON-able description: factors per group and per-member tolerances."""
        groups: dict[str, int] = {}
        for f in self.factors:
            groups[f.group] = groups.get(f.group, 0) + 1
        tol = None
        if self.tolerances is not None:
            tol = {MEMBER_NAMES[i]: t.as_dict() for i, t in enumerate(self.tolerances)}
        mesh = None
        if self.ste_mean_mu is not None:
            mesh = {
                MESH_NAMES[m]: {"ste_mean_um": float(self.ste_mean_mu[m] / UM)}
                for m in range(N_MESH)
            }
        thick = None
        if self.thickness_tolerance is not None:
            thick = {
                f"stage{st + 3}": [float(x / UM) for x in self.thickness_tolerance[st]]
                for st in range(2)
            }
        return {
            "n_factors": self.n_factors,
            "groups": groups,
            "members": tol,
            "meshes": mesh,
            "tooth_thickness_tolerance_um": thick,
        }


def _nominal_base(params: Any, base: str) -> dict[str, np.ndarray]:
    """Base inputs (leading axis 1) from the model's constructors."""
    import warp_scsg

    cls = warp_scsg.InstanceInputs
    inp = cls.nominal(params, n=1) if base == "nominal" else cls.error_free(params, n=1)
    return {k: np.array(v, dtype=np.float64) for k, v in inp.to_dict().items()}


def build_plan(study: Study, params: Any) -> MappingPlan:
    """The factor list and transform of ``study`` for the gearbox ``params``."""
    base = _nominal_base(params, study.base)
    nominal = _nominal_base(params, "nominal")
    factors: list[Factor] = []
    blocks: list[Block] = []

    def add(kind: str, target: str, items: list[tuple[str, str, Distribution]]) -> None:
        cols: list[int] = []
        dists: list[Distribution] = []
        for name, group, dist in items:
            if dist.n_dims == 0:
                cols.append(-1)  # a fixed value consumes no coordinate
            else:
                cols.append(len(factors))
                factors.append(Factor(name, group))
            dists.append(dist)
        blocks.append(Block(kind, tuple(cols), tuple(dists), target))

    ratio = np.asarray(params.ste.harmonic_ratio, dtype=np.float64)
    # a file without a fundamental gets halving weights 1, 1/2, 1/4, ...
    w = ratio / ratio[0] if ratio[0] > 0 else 0.5 ** np.arange(ratio.size, dtype=np.float64)
    fl = flanks()
    tol_spec = study.tolerances
    tols = None
    mu = None
    thickness_T = thickness_gain = None
    pitch_flanks: list[tuple[int, int, int]] = []
    if tol_spec is not None:
        tols = member_tolerances(params, tol_spec.grades)
        alpha = mesh_pressure_angles(params)
        c = tol_spec.coverage
        s_ref = iso1328.grade_factor(tol_spec.reference_grade)
        if tol_spec.ste_mean:
            e0_nom = nominal["ste_mean"][0]
            mu = np.empty(N_MESH)
            for m, (a, b) in enumerate(MESH_MEMBERS):
                sa = iso1328.grade_factor(tol_spec.grades[a])
                sb = iso1328.grade_factor(tol_spec.grades[b])
                mu[m] = e0_nom[m] * math.sqrt(0.5 * (sa * sa + sb * sb)) / s_ref
            add(
                "per_mesh",
                "ste_mean",
                [
                    (
                        f"ste_mean[{MESH_NAMES[m]}]",
                        "ste_mean",
                        Distribution.make("fixed", value=float(mu[m])),
                    )
                    for m in range(N_MESH)
                ],
            )
        tt = tol_spec.tooth_thickness
        if tt is not None:
            T_sn = thickness_tolerances(params, tol_spec.grades, tt.tolerance_um)
            gain = np.zeros(N_MESH)
            gain[6:] = 0.5 * np.cos(alpha[6:])
            items = []
            for st in range(2):
                for n in range(4):
                    dist = _deviation(tt.distribution, 0.5 * float(T_sn[st, n]), c)
                    items.append(
                        (
                            f"tooth_thickness[stage{st + 3},p{n + 1}]",
                            f"tooth_thickness_stage{st + 3}",
                            dist,
                        )
                    )
            add("thickness", "ste_mean", items)
            thickness_T, thickness_gain = T_sn, gain
        if tol_spec.ste_harmonics:
            amp_items = []
            phase_items = []
            for label, meshes in fl:
                g = MEMBER_NAMES.index(label.split("@")[0])
                m0 = meshes[0]
                group = _mesh_group("ste_harmonics", m0)
                # half the total profile deviation is the fundamental's amplitude
                sd = 0.5 * tols[g].F_aT * UM / c
                amp_items.append(
                    (f"profile[{label}]", group, Distribution.make("halfnormal", sd=sd))
                )
                for ell in range(w.size):
                    phase_items.append(
                        (f"profile_phase{ell + 1}[{label}]", group, Distribution.make("phase"))
                    )
            add("flank_amplitude", "ste_harmonic_amplitude", amp_items)
            add("flank_phase", "ste_harmonic_phase", phase_items)
        if tol_spec.runout:
            amp_items = []
            ph_items = []
            for g, name in enumerate(MEMBER_NAMES):
                sd = runout_sigma(tols[g].F_rT, c) * UM
                grp = _member_group("runout", g)
                amp_items.append((f"runout[{name}]", grp, Distribution.make("rayleigh", sd=sd)))
                ph_items.append((f"runout_phase[{name}]", grp, Distribution.make("phase")))
            add("per_member", "runout_amplitude", amp_items)
            add("per_member", "runout_phase", ph_items)
        ov = tol_spec.ovality
        if ov is not None:
            amp_items = []
            ph_items = []
            for st in range(2):
                g = MEMBER_NAMES.index(f"r{st + 3}")
                T = tols[g].F_rT if ov.tolerance_um is None else float(ov.tolerance_um[st])
                grp = f"ovality_r{st + 3}"
                if T == 0.0:
                    amp = Distribution.make("fixed", value=0.0)
                else:
                    amp = Distribution.make("rayleigh", sd=runout_sigma(T, c) * UM)
                amp_items.append((f"ovality[r{st + 3}]", grp, amp))
                ph_items.append((f"ovality_phase[r{st + 3}]", grp, Distribution.make("phase")))
            add("per_ring", "ring_ovality_amplitude", amp_items)
            add("per_ring", "ring_ovality_phase", ph_items)
        pc = tol_spec.pitch
        if pc is not None:
            geo = gear_geometry(params)
            items = []
            for g, name in enumerate(MEMBER_NAMES):
                fp = tols[g].f_pT if pc.single_pitch_um is None else pc.single_pitch_um
                sd = single_pitch_sd(fp, tols[g].F_pT, geo[g].z, c)
                grp = _member_group("pitch", g)
                dist = Distribution.make("normal", mean=0.0, sd=sd * UM)
                # a planet or an idler meshes its two partners with opposite flanks
                # (warp_scsg.excitation.pitch_flank): flank 1 is its second mesh's; a
                # flank that never meshes stays 0 and takes no coordinate
                for side in range(pitch_flank_count(MESH_MEMBERS, g)):
                    pitch_flanks.append((g, side, geo[g].z))
                    items += [(f"pitch[{name},{side},{j}]", grp, dist) for j in range(geo[g].z)]
            add("pitch_teeth", "pitch_deviation", items)
        pe = tol_spec.pin_error
        if pe is not None:
            for target, tols_um, label in (
                ("pin_error_tangential", pe.tangential_um, "tangential"),
                ("pin_error_radial", pe.radial_um, "radial"),
            ):
                items = []
                for st in range(2):
                    T = tols_um[st] * UM
                    for n in range(4):
                        dist = _deviation(pe.distribution, T, c)
                        items.append(
                            (
                                f"pin_{label}[stage{st + 3},p{n + 1}]",
                                f"pin_{label}_stage{st + 3}",
                                dist,
                            )
                        )
                add("per_planet", target, items)
    for v in study.vary:
        per = VARY_QUANTITIES[v.quantity][0]
        if per == "mesh":
            prefix = v.quantity.removesuffix("_scale")
            items = [
                (f"{v.quantity}[{MESH_NAMES[m]}]", _mesh_group(prefix, m), v.dist)
                for m in range(N_MESH)
            ]
            add("per_mesh", v.quantity, items)
        else:
            add("per_instance", v.quantity, [(v.quantity, v.quantity, v.dist)])

    return MappingPlan(
        factors=tuple(factors),
        blocks=tuple(blocks),
        base=base,
        harmonic_weights=w,
        flank_meshes=tuple(m for _, m in fl),
        tolerances=tols,
        ste_mean_mu=mu,
        thickness_tolerance=thickness_T,
        thickness_gain=thickness_gain,
        pitch_flanks=tuple(pitch_flanks),
    )
