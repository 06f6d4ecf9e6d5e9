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

``centre_contact`` (per wheel; the twin's default ``TwinSettings.wheel_contact="steered"`` sets it
for the steered wheels): the wheel's contact points are also moved along the axle onto the
wheel's mid-plane, so the wheel touches the ground in one point under its steering axis, as the
rigid wheel of the thesis (Appendix A). A cylinder's two rim contacts (0.15 m apart) otherwise
resist steering with a Coulomb scrub torque mu_long N w / 2 per wheel (about 10 N m per front
wheel on the Moon, 10-20 times the steering torque of the thesis' model), which makes the
steering stick and slip (docs/scenarios.md, case 2).

The constraint rows are then rebuilt (``mj_makeConstraint``, ``mj_island``,
``mj_projectConstraint``, ``mj_referenceConstraint``). With nothing edited the result is
bitwise equal to ``mj_step`` (mujoco.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

__all__ = ["MU_TINY", "ContactOverride", "rebuild_constraints", "cross3"]

# Coefficient of a direction that should carry no friction. MuJoCo's floor is mjMINMU = 1e-5;
# a smaller value written after collision is used as is by the constraint builder.
MU_TINY = 1e-9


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

    def __post_init__(self) -> None:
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
