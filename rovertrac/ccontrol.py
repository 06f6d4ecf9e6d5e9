"""The controller's C core: the numeric part of a 7-input step in one C call (``_ccontrol.c``).

:meth:`rovertrac.controller.Controller.step` runs, per step, the chain

    state kernel (3.34)-(3.47) → tracking law (4.14)-(4.46) → linearisation (3.23), (3.12), (5.8)
    → observer (6.3)-(6.10) → estimates (5.14)-(5.24), (S1)-(S4) → [sensor estimators]
    → pinv or the thesis optimum (§5.3, distribution_fast) → ratios (5.16) → saturation and anti-windup

where [sensor estimators] is :mod:`rovertrac.force_sensing` for ``controller.estimator``
``wheel-dynamics``, ``suspension`` or ``fused``: the filters (F1) (their SensingState is carried
through the call like the observer's and the law's states), (S1)-(S2) and (W1) with their σ, the
weighted means and :func:`~rovertrac.force_sensing.balance_lateral`, replacing λ0 / n0 before the
allocator exactly as :func:`~rovertrac.force_sensing.corrected_parts` does; the σ columns of the
traction record (``n_sigma``, ``lambda_sigma``) come out of the same call. What those estimators
compute from the options alone (exp of (F1), its noise gain, the hypot of the σ) is evaluated
once here with the reference's expressions (:func:`_sensor_constants`).

``_ccontrol.c`` is a transcription of the Python reference of that chain (it cites the same
equations), with the same order of operations, built with ``-ffp-contract=off`` (no fused
multiply-add): every operation rounds as in Python and sin, cos, atan2, sqrt are the same libm
calls, so the two give the same bits (tests/test_ccontrol.py checks that on random states and
closed loops, and allows 1e-12 of the step's largest magnitude only for a libm whose elementary
functions differ from the ones CPython calls). A Python float's ``x ** 2`` (balance_lateral's σ)
is CPython's float_pow, i.e. libm's pow, and the C calls that same pow; Python's ``sum()`` is
transcribed for both its forms (plain up to 3.11, compensated from 3.12;
tests/test_ccontrol_fused.py).
The C call writes the step's two records straight into a buffer laid out by the existing
:class:`~rovertrac.record_layout.RecordLayout`\\ s (the controller's ``record_layout(7)`` and
:data:`~rovertrac.traction_hook.TRACTION_RECORD`); the Python side copies them into one fresh
read-only buffer per record and builds the same Record, traction record, decision and states
as the reference.

Where the core does not apply, the Python reference runs (:meth:`Controller._step_reference`):

* per controller (:func:`core_for` says why): ``ControllerConfig.compiled`` False, 8 inputs,
  ``fast=False``, ``theta_source="wheels"``, an allocator other than pinv/optimal,
  ``structured=False``, the printed observer form, the adaptive allocation (``TractionConfig.adapt``:
  ``controller.friction`` / ``controller.faults``, :mod:`rovertrac.adaptive`), ``ROVERTRAC_NO_C``
  set, no C compiler (``$CC``, cc, gcc) or a failed build (:func:`unavailable_reason`). Every
  ``controller.estimator`` runs in C (attitude, thesis-flat and the sensor estimators);
* per step (the C call returns a nonzero code): a non-finite input or result, a division by
  zero or the square root of a negative number (where Python raises), or the structural check
  of the optimum failing (:func:`rovertrac.distribution_fast.allocate_optimal_fast` returns
  None and the matrix problem decides).

The same shared object holds the desired trajectory's integration (``rc_traj_block``,
``rc_traj_check``), which :mod:`rovertrac.trajectory` loads through :func:`load` when it first builds
a trajectory.

The shared object is the extension built at install time (``setup.py``), or, in a source tree
that was never built, compiled at first use and cached (:mod:`rovertrac._cbuild`, the developer
fallback; the twin's C step uses the same helper); :func:`origin` says which. tests/test_ccontrol.py and
tests/test_ccontrol_fused.py compare both paths entry by entry.
"""

from __future__ import annotations

import ctypes
import functools
import math
import os
import sys
import threading

import numpy as np

from rovertrac import _cbuild
from rovertrac.control_law import _SQRT2, LawState
from rovertrac.distribution import KILL_PIVOT_RTOL, Decision
from rovertrac.distribution_fast import _DN_RTOL, _LAT_LN
from rovertrac.estimation import com_position
from rovertrac.force_sensing import SENSOR_ESTIMATORS, SensingState, filter_noise_gain
from rovertrac.model.kinematics import KernelConstants
from rovertrac.observer import ObserverState
from rovertrac.record_layout import LazyRecord
from rovertrac.traction_hook import TRACTION_RECORD, TractionState, traction_record
from rovertrac.wheels import WHEELS

__all__ = ["CCore", "core_for", "load", "unavailable_reason", "origin", "CFLAGS"]

_SRC = os.path.join(os.path.dirname(os.path.abspath(__file__)), "_ccontrol.c")
# no contraction of a*b+c into one rounding (fma): every operation rounds as in Python
CFLAGS = _cbuild.CCONTROL_CFLAGS

# the input and auxiliary-output arrays of rc_step, in the order _ccontrol.c names them (checked at load)
_INPUTS = ("YAW", "WA0", "WA1", "WA2", "WA3", "WA4", "WA5", "DP", "E0", "E1", "XB", "YB", "ROLL", "PITCH",
           "YD0", "YD1", "YVD0", "YVD1", "YAD0", "YAD1", "IA0", "IA1", "IB0", "IB1", "OZ0", "OZ1", "OF0", "OF1",
           "OSTARTED")
_AUX = ("NIA0", "NIA1", "NIB0", "NIB1", "SAT", "NZ0", "NZ1", "NF0", "NF1", "VARPI", "GUARD", "PEAK",
        "GB0", "GB1", "GB2", "DH0", "DH1", "MODE", "FALLBACK", "RANKS", "RANK", "ITER", "COST", "NKILLED",
        "KILLED0", "KILLED1", "KILLED2", "KILLED3", "KILLED4", "KILLED5")
# the sensor estimators' inputs and outputs (rovertrac.force_sensing; the estimators wheel-dynamics,
# suspension, fused): the wheel-level channels and the SensingState in, the new (F1) derivatives and σ out
_W6 = tuple(range(6))
_SINPUTS = (*(f"WR{i}" for i in _W6), *(f"SU{i}" for i in _W6), *(f"SR{i}" for i in _W6), "AC0", "AC1", "AC2",
            "GY0", "GY1", "GY2", *(f"WT{i}" for i in _W6), "SSTARTED", *(f"PW{i}" for i in _W6),
            *(f"PWD{i}" for i in _W6), *(f"PSR{i}" for i in _W6), *(f"PSDD{i}" for i in _W6), "PG0", "PG1", "PG2",
            "PGD0", "PGD1", "PGD2")
_SAUX = (*(f"WD{i}" for i in _W6), *(f"SDD{i}" for i in _W6), "GD0", "GD1", "GD2", *(f"SN{i}" for i in _W6),
         *(f"SL{i}" for i in range(8)))
_SENSOR_FORMS = {"wheel-dynamics": 1.0, "suspension": 2.0, "fused": 3.0}  # FORM_* of _ccontrol.c
_Z6, _Z3 = (0.0,) * 6, (0.0,) * 3
_MODES = ("pinv", "straight", "curve")
_FALLBACKS = (None, "over-constrained", "kill-rank-deficient", "no-convergence", "lateral-fighting")
_PINV = Decision("pinv", "pinv")  # what the pinv allocator decides (τa = 0)


def _names(lib, i: int) -> list[str]:
    return [n for n in lib.rc_names(i).decode().split(",") if n]


def unavailable_reason() -> str | None:
    """Why the C core cannot be used in this process (None when it can)."""
    return load()[1]


def load():
    """(the loaded library, None) or (None, why not). ``ROVERTRAC_NO_C`` is read at every call."""
    if os.environ.get(_cbuild.ENV_NO_C):
        return None, f"{_cbuild.ENV_NO_C} is set"
    return _lib()[:2]


def origin() -> str | None:
    """Where the loaded core comes from: ``"extension"`` (built at install time), ``"compiled at
    first use: <why no extension>"`` (the developer fallback), or None (the Python path)."""
    if load()[0] is None:
        return None
    return _lib()[2]


@functools.cache
def _lib():
    """(library, None, origin) or (None, why not, None): the installed extension of ``_ccontrol.c``, else
    the source compiled once (cached on disk); its tables checked against ours."""
    path, info = _cbuild.built(_SRC)
    where = "extension"
    if path is None:
        cc = _cbuild.compiler()
        if cc is None:
            return None, f"{info}, and no C compiler found ($CC, cc, gcc)", None
        if not os.path.isfile(_SRC):
            return None, f"{info}, and the C source {os.path.basename(_SRC)} is not installed", None
        path = _cbuild.build(_SRC, "ccontrol", CFLAGS)
        if path is None:
            return None, f"{info}, and compiling {os.path.basename(_SRC)} with {cc} failed", None
        where = f"compiled at first use: {info}"
    lib = ctypes.CDLL(path)
    lib.rc_names.restype = ctypes.c_char_p
    lib.rc_names.argtypes = [ctypes.c_int]
    lib.rc_step.restype = ctypes.c_int
    lib.rc_pysq.restype = ctypes.c_double
    lib.rc_pysq.argtypes = [ctypes.c_double]
    lib.rc_pysum.restype = ctypes.c_double
    lib.rc_pysum.argtypes = [ctypes.c_int, ctypes.c_void_p, ctypes.c_int]
    # the desired trajectory's integration (rovertrac.trajectory), in the same object
    ptr = ctypes.c_void_p
    lib.rc_matvec2.restype = None
    lib.rc_matvec2.argtypes = [ctypes.c_int, ptr, ptr, ptr]
    lib.rc_traj_block.restype = ctypes.c_int
    lib.rc_traj_block.argtypes = [ptr, ptr, ctypes.c_int, ctypes.c_int, ctypes.c_int, ptr, ptr, ctypes.c_int, *[ptr] * 7]
    lib.rc_traj_check.restype = ctypes.c_int
    lib.rc_traj_check.argtypes = [ptr, ptr, ctypes.c_int]
    if (tuple(_names(lib, 1)) != _INPUTS or tuple(_names(lib, 2)) != _AUX or tuple(_names(lib, 4)) != _SINPUTS
            or tuple(_names(lib, 5)) != _SAUX):
        return None, f"{os.path.basename(_SRC)} and rovertrac/ccontrol.py disagree on the input/output tables", None
    return lib, None, where


def _constants(ctrl) -> dict[str, float]:
    """The named constants of ``_ccontrol.c`` from a controller (its parameters, law and traction config)."""
    p, cfg, law, tc = ctrl.params, ctrl.config, ctrl.law, ctrl._tcfg
    kc = KernelConstants.from_params(p)
    est = tc.estimator
    xc, yc = com_position(p)
    opt = tc.options
    lim = cfg.wheel_torque_limit
    v = {"L": kc.L, "L0": kc.L0, "C": kc.c, "RW": kc.Rw, "LA": kc.l, "K": kc.k, "R": kc.r, "MT": kc.mt, "RX": kc.rx,
         "RY": kc.ry, "M33": kc.m33, "JWZ": kc.Jwz, "JWY": kc.Jwy, "XC": xc, "YC": yc,
         "C_RW": p.geometry.c / p.geometry.Rw, "SQRT2": _SQRT2,
         "ORS": 1.0 if law.kind == "ors" else 0.0, "EPS1": law.eps1, "EPS2": law.eps2, "BETA0": law.beta0,
         "KAPPA": law.kappa, "DT": float(cfg.dt), "LIM": math.inf if lim is None else float(lim),
         "ATTITUDE": 0.0 if tc.estimator_form == "thesis-flat" else 1.0, "GU": p.inertia.gu,  # as traction_step
         "ZR": p.geometry.zcm * p.inertia.mr / kc.mt,  # (S4), as TractionEstimator.force_parts
         "UPS0": float(tc.ups_t[0]), "UPS1": float(tc.ups_t[1]), "UPSILON": tc.upsilon,
         "OBSERVER": 1.0 if tc.observer else 0.0, "KO": tc.Ko, "PD_SV_TOL": tc.pd_sv_tol,
         "OPTIMAL": 1.0 if tc.allocator == "optimal" else 0.0,
         "STEER_THRESHOLD": opt.steer_threshold, "EPS_FIGHT": opt.eps_fight, "SVD_RTOL": opt.svd_rtol,
         "SVD_ATOL": opt.svd_atol, "N_FLOOR": opt.n_floor, "LN_LAT": _LAT_LN[opt.optimal_ln],
         "KILL_RTOL": KILL_PIVOT_RTOL, "DN_RTOL": _DN_RTOL}
    for name, g in (("KI", law.KI), ("KP", law.Kp), ("KD", law.Kd)):
        v.update({f"{name}{i}": float(x) for i, x in enumerate(g)})
    Pi = est.nfm.Psi_inv  # (5.15): n0 = k − Ψ⁻¹[:, 1] m1 − Ψ⁻¹[:, 2] m2
    for i in range(6):
        v[f"KL{i}"], v[f"PA{i}"], v[f"PB{i}"] = float(est.nfm.k[i]), float(Pi[i, 1]), float(Pi[i, 2])
    v.update({f"FD{i}": float(x) for i, x in enumerate(tc.f_diag)})
    v.update(_sensor_constants(ctrl))
    return {k: float(x) for k, x in v.items()}


def _sensor_constants(ctrl) -> dict[str, float]:
    """The constants of the sensor estimators (rovertrac.force_sensing) in ``_ccontrol.c``: what
    the reference recomputes every step from the options alone, evaluated here once with the
    reference's own expressions (so the C core needs no exp and no hypot): a of (F1), the
    state-independent part of (S1)'s variance, (W1)'s σ and the constant terms of
    balance_lateral's σ. Computed for every controller; the C core reads them only when SENSOR
    (the form: 0 the model's, 1 wheel-dynamics, 2 suspension, 3 fused) is nonzero."""
    p, tc = ctrl.params, ctrl._tcfg
    c, mt, rx, ry, m33 = (tc.estimator._c[i] for i in (2, 7, 8, 9, 10))  # balance_lateral's est._c
    opts = tc.sensing
    dt, T = float(ctrl.config.dt), opts.T_s
    s, m = p.suspension, p.inertia
    xy = p.geometry.wheel_xy()
    # force_sensing.rate_filter, filter_noise_gain
    a = math.exp(-dt / T) if T > 0 else 0.0
    gain = filter_noise_gain(dt, T)
    # wheel_estimates: var_s but its last term (σ_tilt F_z)², added in C (numpy's ** 2 is a product)
    arm = np.hypot(xy[:, 0], xy[:, 1])
    var0 = ((s.stiffness6() * opts.sigma_suspension) ** 2 + (s.damping6() * opts.sigma_suspension_rate) ** 2
            + (m.mw * opts.sigma_suspension_rate * gain) ** 2 + (m.mw * opts.sigma_accel) ** 2
            + (m.mw * arm * opts.sigma_gyro * gain) ** 2)
    sig_t = np.full(6, math.hypot(opts.sigma_wheel_torque, m.Jwy * opts.sigma_wheel_rate * gain) / p.geometry.Rw)
    # balance_lateral: σ_M² and c² Σ σ_long² of the centre and rear wheels, (m_t σ_a)²
    sg = [float(x) for x in sig_t]
    sM = math.hypot(m33 * opts.sigma_gyro * gain, math.hypot(rx, ry) * opts.sigma_accel)
    v = {"SENSOR": _SENSOR_FORMS.get(tc.estimator_form, 0.0),
         "PYSUM_NEUMAIER": 1.0 if sys.version_info >= (3, 12) else 0.0,  # what sum() of floats does (py_sum)
         "A_F1": a, "TAU_MAX": float(tc.options.tau_max), "S_JWY": m.Jwy, "S_RW": p.geometry.Rw, "S_MW": m.mw,
         "S_TILT": opts.sigma_tilt, "SM_NORMAL": opts.sigma_model_normal, "SM_LONG": opts.sigma_model_long,
         "SM_LAT": opts.sigma_model_lat, "SM2": sM ** 2, "CCSG": c * c * sum(x * x for x in sg[2:]),
         "MTSA2": (mt * opts.sigma_accel) ** 2}
    for i in range(6):
        v.update({f"WX{i}": xy[i, 0], f"WY{i}": xy[i, 1], f"KS{i}": s.stiffness6()[i], f"CS{i}": s.damping6()[i],
                  f"VS{i}": var0[i], f"SGT{i}": sig_t[i]})
    return v


def core_for(ctrl, state_cls, output_cls):
    """(:class:`CCore` or None, why not) for a :class:`rovertrac.controller.Controller`;
    ``state_cls``, ``output_cls`` are its ControllerState and ControlOutput classes."""
    cfg, tc = ctrl.config, ctrl._tcfg
    why = None
    if not cfg.compiled:
        why = "ControllerConfig.compiled is False"
    elif cfg.n_inputs != 7 or tc is None:
        why = "the C core covers the 7-input step with the traction hook only"
    elif not cfg.fast:
        why = "fast=False runs the matrix reference"
    elif cfg.theta_source != "yaw" or not ctrl._share or tc.estimator is None or tc.estimator.p is not ctrl.params:
        why = "the C core takes θ from the measured yaw with the controller's own estimator"
    elif tc.allocator not in ("pinv", "optimal") or not tc.structured:
        why = f"allocator {tc.allocator!r} (structured={tc.structured}) runs in Python"
    elif tc.observer and tc.observer_form != "lagged-input":
        why = f"observer_form {tc.observer_form!r} runs in Python"
    elif tc.estimator_form not in ("attitude", "thesis-flat", *SENSOR_ESTIMATORS):
        why = f"estimator {tc.estimator_form!r} runs in Python"
    elif tc.adapt is not None:
        why = "the adaptive allocation (controller.friction / controller.faults, rovertrac.adaptive) runs in Python"
    if why is not None:
        return None, why
    lib, why = load()
    if lib is None:
        return None, why
    return CCore(lib, ctrl, state_cls, output_cls), None


class CCore:
    """The C path of one controller (built by :func:`core_for`). :meth:`step` returns the same
    (ControllerState, ControlOutput) as the reference, or None where the reference must decide."""

    def __init__(self, lib, ctrl, state_cls, output_cls) -> None:
        values = _constants(ctrl)
        knames = _names(lib, 0)
        if set(knames) != set(values):
            raise RuntimeError(f"{os.path.basename(_SRC)} and ccontrol._constants name different constants: "
                               f"{sorted(set(knames) ^ set(values))}")
        self._k = (ctypes.c_double * len(knames))(*[values[n] for n in knames])
        rl, tl = ctrl.record_layout, TRACTION_RECORD
        offs = []
        for item in _names(lib, 3):  # "NAME:width"; T_ entries are the traction record's
            name, width = item.split(":")
            layout, base, key = (tl, rl.size, name[2:].lower()) if name.startswith("T_") else (rl, 0, name.lower())
            sl = layout.slices[key]
            if sl.stop - sl.start != int(width):
                raise RuntimeError(f"record entry {key}: the layout has width {sl.stop - sl.start}, the C core {width}")
            offs.append(base + sl.start)
        offs.append(rl.size + tl.size)
        self._off = (ctypes.c_int * len(offs))(*offs)
        # inputs and aux as numpy buffers: filled from a tuple and read by .tolist() in one call each
        # (a ctypes array converts element by element; issue 22's control-step ratio)
        self._in_np = np.zeros(len(_INPUTS))
        self._aux_np = np.zeros(len(_AUX))
        self._in = ctypes.c_void_p(self._in_np.ctypes.data)
        self._aux = ctypes.c_void_p(self._aux_np.ctypes.data)
        # the sensor estimators' buffers (rovertrac.force_sensing), used when the form is one of them
        self._sensor = ctrl._tcfg.estimator_form in SENSOR_ESTIMATORS
        self._sin_np = np.zeros(len(_SINPUTS))
        self._saux_np = np.zeros(len(_SAUX))
        self._sin = ctypes.c_void_p(self._sin_np.ctypes.data)
        self._saux = ctypes.c_void_p(self._saux_np.ctypes.data)
        self._buf = np.zeros(rl.size + tl.size)
        self._pbuf = ctypes.c_void_p(self._buf.ctypes.data)
        self._rec, self._trec = self._buf[:rl.size], self._buf[rl.size:]
        # the Record of a step: the controller's keys in order, its buffer's entries views made when read
        self._rlazy, self._rorder = ctrl._rec_lazy, ctrl._rec_order
        self._t7_steer = tl.slices["tau7"].start + 6
        self._fn = lib.rc_step
        self._lock = threading.Lock()  # one scratch buffer per controller
        self._sample6 = ctrl._sample6
        self._observer = bool(ctrl._tcfg.observer)
        self._optimal = ctrl._tcfg.allocator == "optimal"
        self._State, self._Output = state_cls, output_cls

    def step(self, state, meas):
        """One step (Controller.step's contract), or None: then run the reference."""
        ls, ts = state.law, state.traction
        ob = ts.obs
        (z0, z1), (f0, f1) = ob.e2_dot, ob.u_filt
        t = meas.t
        sensor, sens, sigma = self._sensor, ts.sens, None
        if sensor:  # the wheel-level channels and the filters' state (force_sensing.sensing_update)
            wr, sr, gy = meas.wheel_rate.tolist(), meas.suspension_rate.tolist(), meas.gyro.tolist()
            go = sens is not None and sens.started
            sens_in = (*wr, *meas.suspension.tolist(), *sr, *meas.accel.tolist(), *gy, *meas.wheel_torque.tolist(),
                       *((1.0, *sens.w, *sens.w_dot, *sens.sr, *sens.s_dd, *sens.g, *sens.g_dot) if go else
                         (0.0, *_Z6, *_Z6, *_Z6, *_Z6, *_Z3, *_Z3)))
        with self._lock:
            self._in_np[:] = (meas.yaw, *meas.wheel_angle.tolist(), meas.steer_angle.item(0), meas.wheel_rate.item(0),
                              meas.steer_rate.item(0), *meas.base_xy.tolist(), *meas.roll_pitch.tolist(), *self._sample6(t),
                              *ls.int_e, *ls.int2_e, z0, z1, f0, f1, 1.0 if ob.started else 0.0)
            if sensor:
                self._sin_np[:] = sens_in
            if self._fn(self._k, self._off, self._in, self._pbuf, self._aux, self._sin, self._saux):
                return None
            rb, tb = self._rec.copy(), self._trec.copy()
            (na1, na2, nb1, nb2, sat, nz0, nz1, nf0, nf1, varpi, guard, peak, g0, g1, g2, dh0, dh1,
             mode, fb, ranks, rank, it, cost, nk, *kill) = self._aux_np.tolist()
            if sensor:
                so = self._saux_np.tolist()
        if sensor:  # the next SensingState and the σ of the record (traction_step's sensor branch)
            sens = SensingState(True, tuple(wr), tuple(so[0:6]), tuple(sr), tuple(so[6:12]), tuple(gy),
                                tuple(so[12:15]))
            sigma = (so[15:21], so[21:29])
        rb.setflags(write=False)
        tb.setflags(write=False)
        if self._optimal:
            rank = int(rank)
            nk, ranks = int(nk), int(ranks)
            dec = Decision("optimal", _MODES[int(mode)], tuple([WHEELS[int(j)] for j in kill[:nk]]) if nk else (),
                           _FALLBACKS[int(fb)],
                           {"Qf": 5} if ranks == 1 else {"Ql": rank} if ranks == 2 else
                           {"Ql": rank, "Qfl_cols": 5 - rank, "Qfl": 5 - rank} if ranks == 3 else {},
                           int(it), cost)
        else:
            dec = _PINV
        if sigma is None:
            trec = traction_record(tb, tb.item(self._t7_steer), varpi, guard != 0.0, peak, (g0, g1, g2), dec)
        else:
            trec = traction_record(tb, tb.item(self._t7_steer), varpi, guard != 0.0, peak, (g0, g1, g2), dec, sigma)
        rec = LazyRecord.of({"traction": trec, "t": t, "saturated": sat}, rb, self._rlazy, self._rorder)
        law = ls if sat else LawState((na1, na2), (nb1, nb2))
        obs = ObserverState((nz0, nz1), True, (nf0, nf1)) if self._observer else ob
        nxt = self._State._of(law, TractionState(obs, (dh0, dh1), varpi, ts.steps + 1, sens), state.k + 1)
        return nxt, self._Output._of(rec["tau_wheels"], rec["tau_steer"], rec)
