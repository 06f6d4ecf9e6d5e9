"""Friction in the wheel frame: the contact override between ``mj_step1`` and ``mj_step2``.

MuJoCo builds contact frames whose first tangent follows world +Y (mujoco.md), so per-axis
coefficients need a frame that follows the wheel. After collision detection this module
rewrites, vectorised over ``d.contact``, every wheel contact's frame and friction:

* wheel axes at a contact with normal n and axle a: ``t_long = a x n / |a x n|``,
  ``t_lat = n x t_long``;
* ``"elliptic"`` / ``"pyramidal"``: frame (n, t_long, t_lat), friction (mu_long, mu_lat);
* ``"box"``: each wheel has two coincident collision geoms A and B, so each contact point
  comes twice. A gets the single friction direction along the box diagonal
  ``mu_long t_long + mu_lat t_lat``, B along ``mu_long t_long - mu_lat t_lat``, each with
  friction (hypot(mu_long, mu_lat), tiny). The normal force splits freely between the two,
  so the reachable set is the convex hull of the four box corners: exactly
  |f_long| <= mu_long N, |f_lat| <= mu_lat N (the thesis' "Scaled Box", §5.5).
  With mu_lat = 0 both contacts act along t_long only.

``centre_contact`` (per wheel; ``TwinSettings.wheel_contact="steered"``, the default before ``"tread"``,
sets it for the steered wheels): the wheel's contact points are also moved along the axle onto the
wheel's mid-plane, so the wheel touches the ground in one point under its steering axis, as the
rigid wheel of the thesis (Appendix A). A cylinder's two rim contacts (0.15 m apart) otherwise
resist steering with a Coulomb scrub torque mu_long N w / 2 per wheel (about 10 N m per front
wheel on the Moon, 10-20 times the steering torque of the thesis' model), which makes the
steering stick and slip (docs/scenarios.md, case 2).

``tread_slices`` (per wheel, K; ``TwinSettings.wheel_contact="tread"`` sets K = ``TREAD_SLICES`` for
the centre and rear wheels and K = 1, the mid-plane, for the steered wheels): the wheel's contacts
with one collision geom are replaced by K contacts across its width b. Slice j sits at the axle offset
s_j = -b/2 + (j + 1/2) b / K (strip mid-points) on the lowest point of the wheel's circle in that
slice along the mean contact normal n (toward the wheel): p_j = c + s_j a - R u, u = n - (n.a) a
normalised. Its depth is that of the most penetrating of the ground planes (normal n) through
MuJoCo's contacts of that geom (on a plane all coincide, so it is exact there); slices out of
contact are dropped. MuJoCo's own contacts stay in ``d.contact`` with ``exclude = 1`` (skipped
by the constraint build, force 0). Each slice is a soft contact: with K >= 2, solref
(K/2 TREAD_SOFTENING tc, dampratio / sqrt(K/2)) scales MuJoCo's reference acceleration, hence the
row force at a given depth and rate, by 2/K (times 1/TREAD_SOFTENING^2 on the spring and
1/TREAD_SOFTENING on the damper) for any impedance (solimp unchanged): K slices of a level wheel are
together as stiff and as damped as MuJoCo's two rim contacts of one geom, softened by
TREAD_SOFTENING^2 (spring) and TREAD_SOFTENING (damper). A single slice (K = 1, the steered wheels)
gets the same spring with MuJoCo's own damping ratio, solref (TREAD_SOFTENING tc / sqrt(2), dampratio)
(the general form is (sqrt(K/2 max(K/2, 1)) TREAD_SOFTENING tc, dampratio / sqrt(max(K/2, 1)))): the
2/K rule would give one row sqrt(2) times MuJoCo's ratio. Why it matters: in a steady turn the
outer steered wheel skids sideways at |f_lat| = mu_lat N, and MuJoCo's soft convex contact pushes a
sliding contact apart (its friction rows' velocity reference enters the cone); the wheel then
climbed out of its one row at constant load (~0.4 mm/s) until the row's depth reached 0, the row was
dropped and the wheel fell back (FR 107 % single-step swing at dp 0.3 rad). With the lower damping
it holds at dp 0.2 and 0.3 rad (<= 2 %), not at 0.4 rad (tests/test_twin_tread.py, docs/results.md) (static
sag about 0.4-0.5 mm on the rover instead of 20-30 um; the static normals still sum to the weight
and split over the axles as with the rigid contact, tests/test_twin_tread.py). The friction rows
keep that softened reference too (with MuJoCo's stiffer one the chatter came back). The load therefore spreads across the tread in proportion to each slice's depth and
the centre of pressure moves continuously with roll instead of jumping between the rims. The
friction edit below then treats every slice as one contact point (box: A and B geoms each get
their slices, at the same points).

The constraint rows are then rebuilt (``mj_makeConstraint``, ``mj_island``,
``mj_projectConstraint``, ``mj_referenceConstraint``). With nothing edited the result is
bitwise equal to ``mj_step`` (mujoco.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

__all__ = ["MU_TINY", "TREAD_SLICES", "TREAD_SOFTENING", "ContactOverride", "rebuild_constraints", "cross3"]

# Coefficient of a direction that should carry no friction. MuJoCo's floor is mjMINMU = 1e-5;
# a smaller value written after collision is used as is by the constraint builder.
MU_TINY = 1e-9

# Contact points across the tread of a wheel of the twin's ``wheel_contact="tread"`` (module docstring;
# 5 strips of b/5).
TREAD_SLICES = 5
# Time-constant factor of the tread slices over MuJoCo's rigid contact: the wheel's contact stiffness
# 1/TREAD_SOFTENING^2 of MuJoCo's (static sag ~0.5 mm instead of ~20 um on the rover). With MuJoCo's
# stiffness (factor 1) a 1e-4 rad roll lifts a slice edge and the 5-slice tread still jumped 117-120 %
# in the steady turn of tests/test_twin_tread.py; 5 is the first value tried that holds every slice in
# contact there (10 gave the same, within 6 %), so it is chosen to show the effect (docs/results.md).
TREAD_SOFTENING = 5.0
# [m] a slice is a contact while its depth is below this (0: penetrating; 1e-5 and 1e-4 m did not
# stop the steered wheel's drop-outs, docs/results.md)
TREAD_MARGIN = 0.0


_I1 = np.array([1, 2, 0])
_I2 = np.array([2, 0, 1])


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of (k, 3) arrays."""
    return a[:, _I1] * b[:, _I2] - a[:, _I2] * b[:, _I1]


def rebuild_constraints(m: mujoco.MjModel, d: mujoco.MjData) -> None:
    """Rebuild the constraint rows after editing ``d.contact`` (mujoco.md, override step)."""
    mujoco.mj_makeConstraint(m, d)
    mujoco.mj_island(m, d)
    mujoco.mj_projectConstraint(m, d)
    mujoco.mj_referenceConstraint(m, d)


@dataclass
class ContactOverride:
    """Vectorised wheel-frame friction edit of one model.

    Parameters
    ----------
    geom_wheel : (ngeom,) int, the wheel index (0..nw-1) of each wheel collision geom, -1 otherwise.
    geom_sign : (ngeom,) float, +1 for A geoms and -1 for B geoms (box diagonal sign).
    wheel_body : (nw,) int, body id of each wheel (its local y axis is the axle).
    mu_long, mu_lat : (nw,) default coefficients per wheel.
    cone : "box" | "elliptic" | "pyramidal".
    patches : (P, 6) rows [x_min, x_max, y_min, y_max, mu_long, mu_lat]; later rows win.
    track_normals : keep ``wheel_normal`` (mean contact normal per wheel) up to date.
    centre_contact : (nw,) bool or one bool for all: move that wheel's contacts along the axle onto
        its mid-plane (module docstring).
    tread_slices : (nw,) int or one int: replace that wheel's contacts by that many soft slices across
        its width (0: MuJoCo's contacts; 1: one point on the mid-plane; module docstring); needs
        ``wheel_radius`` and ``wheel_half_width`` [m].
    """

    geom_wheel: np.ndarray
    geom_sign: np.ndarray
    wheel_body: np.ndarray
    mu_long: np.ndarray
    mu_lat: np.ndarray
    cone: str
    patches: np.ndarray
    track_normals: bool = False
    centre_contact: bool | np.ndarray = False
    tread_slices: int | np.ndarray = 0
    wheel_radius: float = 0.0
    wheel_half_width: float = 0.0

    def __post_init__(self) -> None:
        self.tread_slices = np.broadcast_to(np.asarray(self.tread_slices, dtype=np.int64), (len(self.wheel_body),)).copy()
        self._any_tread = bool((self.tread_slices > 0).any())
        kmax = max(int(self.tread_slices.max()), 1)
        self.tread_offsets = np.zeros((len(self.wheel_body), kmax))  # s_j [m] per wheel, strip mid-points
        for i, k in enumerate(self.tread_slices):
            if k > 0:
                self.tread_offsets[i, :k] = self.wheel_half_width * ((2.0 * np.arange(k) + 1.0) / k - 1.0)
        # solref of a slice: (tc sqrt(K/2 max(K/2, 1)) TREAD_SOFTENING, dampratio / sqrt(max(K/2, 1))) (module docstring)
        self.tread_scale = self.tread_slices / 2.0
        self.centre_contact = np.broadcast_to(np.asarray(self.centre_contact, dtype=bool), (len(self.wheel_body),)).copy()
        self._any_centre = bool(self.centre_contact.any())
        self.geom_wheel = np.array(self.geom_wheel, dtype=np.int64)
        self.geom_sign = np.array(self.geom_sign, dtype=float)
        self.wheel_body = np.array(self.wheel_body, dtype=np.int64)
        self.mu_long = np.array(self.mu_long, dtype=float)
        self.mu_lat = np.array(self.mu_lat, dtype=float)
        self.patches = np.array(self.patches, dtype=float).reshape(-1, 6)
        self.box = self.cone == "box"
        nw = len(self.wheel_body)
        self.wheel_normal = np.tile([0.0, 0.0, 1.0], (nw, 1))  # (nw, 3) mean contact normal, toward the wheel
        self._axle_cols = np.array([1, 4, 7])

    def apply(self, m: mujoco.MjModel, d: mujoco.MjData) -> int:
        """Edit the wheel contacts of ``d`` in place; return how many were edited (0: nothing to rebuild)."""
        n = d.ncon
        if n == 0:
            return 0
        if self._any_tread:
            self._tread(m, d)
            n = d.ncon
        con = d.contact
        geom = con.geom
        gw = self.geom_wheel[geom]  # (n, 2)
        w2 = gw[:, 1]
        on2 = w2 >= 0
        w = np.where(on2, w2, gw[:, 0])
        sel = w >= 0
        if not sel.all():
            idx = np.flatnonzero(sel)
            if idx.size == 0:
                return 0
        else:
            idx = None
        frame = con.frame  # (n, 9) view
        nrm = frame[:, 0:3] if idx is None else frame[idx, 0:3]
        if idx is not None:
            w, on2, geom = w[idx], on2[idx], geom[idx]
        xm = d.xmat[self.wheel_body[w]]  # (k, 9)
        axle = xm[:, self._axle_cols]
        tl = cross3(axle, nrm)
        tl /= np.sqrt(np.einsum("ij,ij->i", tl, tl))[:, None]
        tt = cross3(nrm, tl)
        mul = self.mu_long[w]
        mut = self.mu_lat[w]
        if self.patches.shape[0]:
            pos = con.pos if idx is None else con.pos[idx]
            px, py = pos[:, 0], pos[:, 1]
            for x0, x1, y0, y1, pl, pt in self.patches:
                inside = (px >= x0) & (px <= x1) & (py >= y0) & (py <= y1)
                if inside.any():
                    mul = np.where(inside, pl, mul)
                    mut = np.where(inside, pt, mut)
        fr = np.zeros((len(w), 5))
        if self.box:
            gsel = np.where(on2, geom[:, 1], geom[:, 0])
            smut = self.geom_sign[gsel] * mut
            d1 = mul[:, None] * tl + smut[:, None] * tt
            hyp = np.sqrt(mul * mul + mut * mut)
            d1 /= hyp[:, None]
            t1, t2 = d1, cross3(nrm, d1)
            fr[:, 0] = hyp
            fr[:, 1] = MU_TINY
        else:
            t1, t2 = tl, tt
            fr[:, 0] = mul
            fr[:, 1] = np.maximum(mut, MU_TINY)
        newf = np.concatenate([nrm, t1, t2], axis=1)
        if self._any_centre:  # onto the wheel's mid-plane: one contact point under the steering axis
            pos = con.pos if idx is None else con.pos[idx]
            rel = pos - d.xpos[self.wheel_body[w]]
            shift = (np.einsum("ij,ij->i", rel, axle) * self.centre_contact[w])[:, None] * axle
            if idx is None:
                con.pos[:] = pos - shift
            else:
                con.pos[idx] = pos - shift
        if idx is None:
            frame[:] = newf
            con.friction[:] = fr
        else:
            frame[idx] = newf
            con.friction[idx] = fr
        if self.track_normals:
            up = np.where(on2[:, None], nrm, -nrm)  # normal pointing toward the wheel
            acc = np.zeros_like(self.wheel_normal)
            np.add.at(acc, w, up)
            norm = np.linalg.norm(acc, axis=1)
            ok = norm > 0
            self.wheel_normal[ok] = acc[ok] / norm[ok, None]
        return len(w)

    def _tread(self, m: mujoco.MjModel, d: mujoco.MjData) -> None:
        """Replace the contacts of every ``tread_contact`` wheel geom by its tread slices (module docstring).

        Same arithmetic and order as ``rt_tread`` in ``_cstep.c``: wheel geoms in increasing id,
        slices j = 0..K-1, each appended with ``mj_addContact`` (dropped if the arena is full)."""
        n0 = d.ncon
        con = d.contact
        geom = con.geom
        gw = self.geom_wheel[geom]
        on2 = gw[:, 1] >= 0
        w = np.where(on2, gw[:, 1], gw[:, 0])
        wg = np.where(on2, geom[:, 1], geom[:, 0])
        sel = (w >= 0) & (con.exclude == 0)
        sel &= self.tread_slices[np.maximum(w, 0)] > 0
        if not sel.any():
            return
        R = self.wheel_radius
        groups = [(g, np.flatnonzero(sel & (wg == g))) for g in np.unique(wg[sel])]
        for g, idx in groups:
            i0 = int(idx[0])
            wi = int(w[i0])
            body = self.wheel_body[wi]
            sc = float(self.tread_scale[wi])
            sgn = 1.0 if on2[i0] else -1.0
            nrm = con.frame[idx, 0:3]
            up = sgn * nrm.sum(axis=0)
            up /= np.sqrt(up @ up)
            ground = con.pos[idx] - 0.5 * con.dist[idx][:, None] * (sgn * nrm)  # ground points of MuJoCo's contacts
            a = d.xmat[body][self._axle_cols]
            u = up - (up @ a) * a
            u /= np.sqrt(u @ u)
            pts = d.xpos[body] + self.tread_offsets[wi, :self.tread_slices[wi], None] * a - R * u  # (K, 3) lowest point of each slice
            depth = ((pts[:, None, :] - ground[None, :, :]) @ up).min(axis=1)  # signed distance, < 0: penetrating
            tmpl = d.contact[i0]
            tc, dr = float(tmpl.solref[0]), float(tmpl.solref[1])
            new = mujoco.MjContact()
            new.geom[:] = tmpl.geom
            new.geom1, new.geom2 = int(tmpl.geom1), int(tmpl.geom2)
            new.dim, new.includemargin, new.mu = int(tmpl.dim), float(tmpl.includemargin), float(tmpl.mu)
            new.friction[:], new.solimp[:], new.solreffriction[:] = tmpl.friction, tmpl.solimp, tmpl.solreffriction
            sd = max(sc, 1.0)  # one slice row alone keeps MuJoCo's damping ratio (module docstring)
            new.solref[:] = (tc * np.sqrt(sc * sd) * TREAD_SOFTENING, dr / np.sqrt(sd))
            new.frame[:] = tmpl.frame
            new.elem[:], new.flex[:], new.vert[:] = tmpl.elem, tmpl.flex, tmpl.vert
            new.adhesion, new.surfacevel[:] = float(tmpl.adhesion), tmpl.surfacevel
            new.exclude, new.efc_address = 0, -1
            con.exclude[idx] = 1
            for j in range(len(pts)):
                if depth[j] >= TREAD_MARGIN:
                    continue
                new.dist = float(depth[j])
                new.pos[:] = pts[j] - 0.5 * depth[j] * up  # midway between the wheel point and the ground
                if mujoco.mj_addContact(m, d, new):
                    break
            con = d.contact
        return None
