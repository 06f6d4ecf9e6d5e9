/* The numeric core of one 7-input control step (rovertrac.ccontrol), a transcription of the
 * Python reference, line for line and in the same order of operations:
 *
 *   state kernel      rovertrac/model/kinematics.py  StateKernel.__call__, look_ahead
 *   tracking law      rovertrac/control_law.py       TrackingLaw.step_scalars, _s, _beta
 *   linearisation     rovertrac/linearize.py         FastLinearizer.from_state
 *   traction hook     rovertrac/traction_hook.py     traction_step (pinv, optimal)
 *   observer          rovertrac/observer.py          observer_step_filtered_scalar,
 *                                                    disturbance_magnitude; estimation.pd
 *   estimates         rovertrac/estimation.py        gravity_in_body, gravity_terms, mu,
 *                                                    force_parts, forces_at
 *   thesis optimum    rovertrac/distribution_fast.py allocate_optimal_fast, _fight,
 *                                                    _cholesky_solve, tau_a_of_delta
 *   controller        rovertrac/controller.py        Controller._step_reference
 *   sensor estimators rovertrac/force_sensing.py     sensing_update, rate_filter (F1),
 *                                                    suspension_force (S1)-(S2),
 *                                                    wheel_dynamics_force (W1), wheel_estimates,
 *                                                    _wmean, corrected_parts, balance_lateral
 *
 * and, in the same shared object, the desired trajectory's integration (rc_traj_block,
 * rc_traj_check at the end of this file: rovertrac/trajectory.py _build_block, _checked_grid).
 *
 * Equations are cited as in the Python; the comments there explain them. Whatever this core
 * does not decide the way the reference does it refuses with a nonzero code and the Python
 * reference runs instead: a non-finite input or result, a division by zero or the square
 * root of a negative number (where Python raises), the structural check of the optimum
 * (distribution_fast fact 2) failing. Built with -ffp-contract=off so that every product and
 * sum is rounded as in Python; sin, cos, atan2 are the same libm calls as Python's math module
 * and sqrt is correctly rounded in both: the two paths give the same bits. A Python float's
 * ``x ** 2`` is CPython's float_pow, i.e. libm's pow(|x|, 2.0): py_sq calls that same pow
 * through a pointer the compiler cannot fold into x * x; numpy's ``array ** 2`` is np.square, a
 * product, and is written as one. Python's sum() of floats is reproduced by py_sum (plain
 * left-to-right addition from 0.0 up to CPython 3.11, Neumaier's compensated sum from 3.12).
 * The constant parts of the sensor estimators (exp of (F1), the noise gain, every hypot) are
 * computed once in Python (rovertrac.ccontrol._constants) with the reference's own expressions.
 *
 * The three tables below name the entries of the constant, input and auxiliary-output arrays;
 * rovertrac/ccontrol.py reads the names (rc_names) and refuses the library if its own tuples
 * differ. The two records are written at the offsets rovertrac/ccontrol.py takes from the
 * RecordLayouts (rovertrac.controller.record_layout(7), rovertrac.traction_hook.TRACTION_RECORD).
 */
#include <math.h>
#include <string.h>

#define CONSTANTS(X) \
    X(L) X(L0) X(C) X(RW) X(LA) X(K) X(R) X(MT) X(RX) X(RY) X(M33) X(JWZ) X(JWY) X(XC) X(YC) \
    X(C_RW) X(SQRT2) \
    X(KI0) X(KI1) X(KI2) X(KI3) X(KP0) X(KP1) X(KP2) X(KP3) X(KD0) X(KD1) X(KD2) X(KD3) \
    X(ORS) X(EPS1) X(EPS2) X(BETA0) X(KAPPA) X(DT) X(LIM) \
    X(ATTITUDE) X(GU) X(ZR) \
    X(KL0) X(KL1) X(KL2) X(KL3) X(KL4) X(KL5) \
    X(PA0) X(PA1) X(PA2) X(PA3) X(PA4) X(PA5) X(PB0) X(PB1) X(PB2) X(PB3) X(PB4) X(PB5) \
    X(FD0) X(FD1) X(FD2) X(FD3) X(FD4) X(FD5) X(FD6) X(FD7) X(UPS0) X(UPS1) X(UPSILON) \
    X(OBSERVER) X(KO) X(PD_SV_TOL) X(OPTIMAL) \
    X(STEER_THRESHOLD) X(EPS_FIGHT) X(SVD_RTOL) X(SVD_ATOL) X(N_FLOOR) X(LN_LAT) X(KILL_RTOL) X(DN_RTOL) \
    X(SENSOR) X(PYSUM_NEUMAIER) X(A_F1) X(TAU_MAX) X(S_JWY) X(S_RW) X(S_MW) X(S_TILT) \
    X(WX0) X(WX1) X(WX2) X(WX3) X(WX4) X(WX5) X(WY0) X(WY1) X(WY2) X(WY3) X(WY4) X(WY5) \
    X(KS0) X(KS1) X(KS2) X(KS3) X(KS4) X(KS5) X(CS0) X(CS1) X(CS2) X(CS3) X(CS4) X(CS5) \
    X(VS0) X(VS1) X(VS2) X(VS3) X(VS4) X(VS5) X(SGT0) X(SGT1) X(SGT2) X(SGT3) X(SGT4) X(SGT5) \
    X(SM_NORMAL) X(SM_LONG) X(SM_LAT) X(SM2) X(CCSG) X(MTSA2)

/* the sensor estimators' inputs (rovertrac.force_sensing; read only when SENSOR != 0): the
 * measurement's wheel-level channels, then the SensingState the step starts from */
#define SINPUTS(X) \
    X(WR0) X(WR1) X(WR2) X(WR3) X(WR4) X(WR5) X(SU0) X(SU1) X(SU2) X(SU3) X(SU4) X(SU5) \
    X(SR0) X(SR1) X(SR2) X(SR3) X(SR4) X(SR5) X(AC0) X(AC1) X(AC2) X(GY0) X(GY1) X(GY2) \
    X(WT0) X(WT1) X(WT2) X(WT3) X(WT4) X(WT5) X(SSTARTED) \
    X(PW0) X(PW1) X(PW2) X(PW3) X(PW4) X(PW5) X(PWD0) X(PWD1) X(PWD2) X(PWD3) X(PWD4) X(PWD5) \
    X(PSR0) X(PSR1) X(PSR2) X(PSR3) X(PSR4) X(PSR5) X(PSDD0) X(PSDD1) X(PSDD2) X(PSDD3) X(PSDD4) X(PSDD5) \
    X(PG0) X(PG1) X(PG2) X(PGD0) X(PGD1) X(PGD2)

/* their outputs: the new filtered derivatives (F1) and the σ of the records (NaN: the model's) */
#define SAUX(X) \
    X(WD0) X(WD1) X(WD2) X(WD3) X(WD4) X(WD5) X(SDD0) X(SDD1) X(SDD2) X(SDD3) X(SDD4) X(SDD5) \
    X(GD0) X(GD1) X(GD2) \
    X(SN0) X(SN1) X(SN2) X(SN3) X(SN4) X(SN5) X(SL0) X(SL1) X(SL2) X(SL3) X(SL4) X(SL5) X(SL6) X(SL7)

#define INPUTS(X) \
    X(YAW) X(WA0) X(WA1) X(WA2) X(WA3) X(WA4) X(WA5) X(DP) X(E0) X(E1) X(XB) X(YB) X(ROLL) X(PITCH) \
    X(YD0) X(YD1) X(YVD0) X(YVD1) X(YAD0) X(YAD1) X(IA0) X(IA1) X(IB0) X(IB1) \
    X(OZ0) X(OZ1) X(OF0) X(OF1) X(OSTARTED)

#define AUX(X) \
    X(NIA0) X(NIA1) X(NIB0) X(NIB1) X(SAT) X(NZ0) X(NZ1) X(NF0) X(NF1) X(VARPI) X(GUARD) X(PEAK) \
    X(GB0) X(GB1) X(GB2) X(DH0) X(DH1) \
    X(MODE) X(FALLBACK) X(RANKS) X(RANK) X(ITER) X(COST) X(NKILLED) \
    X(KILLED0) X(KILLED1) X(KILLED2) X(KILLED3) X(KILLED4) X(KILLED5)

/* record entries (offsets from the layouts): controller record, then traction record */
#define FIELDS(X) \
    X(Q, 7) X(ETA, 2) X(Y, 2) X(Y_DOT, 2) X(Y_D, 2) X(YD_DOT, 2) X(YD_DDOT, 2) X(E, 2) X(E_DOT, 2) X(V_EQ, 2) \
    X(V_S, 2) X(V, 2) X(U, 2) X(W, 2) X(MU, 2) X(U_F, 2) X(TAU_WHEELS, 6) X(TAU_STEER, 2) X(TAU_PAR, 7) \
    X(TAU_NULL, 7) X(TAU, 7) \
    X(T_TAU7, 7) X(T_TAU_PAR7, 7) X(T_TAU_NULL, 7) X(T_TAU_A, 5) X(T_TAU_WHEELS, 6) X(T_LAMBDA_HAT, 8) \
    X(T_LAMBDA_WHEELS, 12) X(T_N_HAT, 6) X(T_N_HAT_THESIS, 6) X(T_H, 3) X(T_D_HAT, 2) X(T_RATIOS, 8) \
    X(T_RATIOS_WHEELS, 12)

#define ENUM_K(n) K_##n,
#define ENUM_I(n) I_##n,
#define ENUM_A(n) A_##n,
#define ENUM_SI(n) SI_##n,
#define ENUM_SA(n) SA_##n,
#define ENUM_F(n, w) F_##n,
#define NAME(n) #n ","
#define NAMEW(n, w) #n ":" #w ","
enum { CONSTANTS(ENUM_K) N_K };
enum { INPUTS(ENUM_I) N_I };
enum { AUX(ENUM_A) N_A };
enum { FIELDS(ENUM_F) N_F };
enum { SINPUTS(ENUM_SI) N_SI };
enum { SAUX(ENUM_SA) N_SA };

static const char *const NAMES[6] = {CONSTANTS(NAME), INPUTS(NAME), AUX(NAME), FIELDS(NAMEW), SINPUTS(NAME),
                                     SAUX(NAME)};

/* The comma-separated names of table i (0 constants, 1 inputs, 2 aux, 3 record fields as name:width,
 * 4 sensor inputs, 5 sensor outputs). */
const char *rc_names(int i) { return (i >= 0 && i < 6) ? NAMES[i] : ""; }

/* estimator forms (SENSOR): the model's (attitude, thesis-flat) or rovertrac.force_sensing's */
enum { FORM_MODEL, FORM_WHEEL_DYNAMICS, FORM_SUSPENSION, FORM_FUSED };

/* return codes */
#define RC_OK 0
#define RC_STRUCTURE 1 /* allocate_optimal_fast would return None: the matrix problem decides */
#define RC_NUMERIC 2   /* non-finite, division by zero, sqrt of a negative: the reference decides */

/* decision codes (rovertrac.ccontrol maps them back to the reference's strings) */
enum { MODE_PINV, MODE_STRAIGHT, MODE_CURVE };
enum { FB_NONE, FB_OVER, FB_KILL_RANK, FB_NO_CONV, FB_LAT_FIGHT };
enum { RANKS_NONE, RANKS_QF, RANKS_QL, RANKS_QL_QFL };

typedef struct { int bad; } guard_t;

/* Python raises on x/0 and sqrt(x < 0): flag it and let the reference run. */
static inline double dv(guard_t *g, double a, double b) {
    if (b == 0.0) { g->bad = 1; return 0.0; }
    return a / b;
}
static inline double sq(guard_t *g, double a) {
    if (a < 0.0) { g->bad = 1; return 0.0; }
    return sqrt(a);
}
static inline double sgn1(double x) { return x >= 0.0 ? 1.0 : -1.0; }

/* libm's pow, called through a pointer so that the compiler cannot fold pow(x, 2.0) into x * x */
static double (*volatile libm_pow)(double, double) = pow;

/* A Python float's x ** 2 (CPython float_pow): 0.0 for x == 0, else libm pow(|x|, 2.0) (an even
 * power: no sign); an overflow raises OverflowError there (flagged here). */
static inline double py_sq(guard_t *g, double x) {
    if (x == 0.0) return 0.0;
    double r = libm_pow(fabs(x), 2.0);
    if (isinf(r)) g->bad = 1;
    return r;
}

/* Python's sum() of n >= 1 floats (the start 0 is an int: the first term is 0.0 + x[0]): plain
 * left-to-right addition in CPython <= 3.11; from 3.12 Neumaier's compensated sum (bltinmodule.c
 * builtin_sum_impl: t = s + x; c += |s| >= |x| ? (s - t) + x : (x - t) + s; at the end s + c when
 * c is nonzero and finite). */
static double py_sum(int neumaier, const double *x, int n) {
    double s = 0.0 + x[0];
    if (!neumaier) {
        for (int i = 1; i < n; i++) s += x[i];
        return s;
    }
    double c = 0.0;
    for (int i = 1; i < n; i++) {
        double t = s + x[i];
        if (fabs(s) >= fabs(x[i])) c += (s - t) + x[i];
        else c += (x[i] - t) + s;
        s = t;
    }
    if (c != 0.0 && isfinite(c)) s += c;
    return s;
}

/* py_sq for the tests (tests/test_ccontrol_fused.py compares it with Python's x ** 2); NaN where Python raises */
double rc_pysq(double x) {
    guard_t g = {0};
    double r = py_sq(&g, x);
    return g.bad ? NAN : r;
}

/* py_sum for the tests (tests/test_ccontrol_fused.py compares it with sum() and its 3.12 form) */
double rc_pysum(int neumaier, const double *x, int n) { return n > 0 ? py_sum(neumaier, x, n) : 0.0; }

/* _wmean: the weighted least-squares mean of a (σ sa) and b (σ sb); either σ <= 0: that one, exact */
static inline void wmean(guard_t *g, double a, double sa, double b, double sb, double *m, double *s) {
    if (sa <= 0.0) { *m = a; *s = 0.0; return; }
    if (sb <= 0.0) { *m = b; *s = 0.0; return; }
    double wa = dv(g, 1.0, sa * sa), wb = dv(g, 1.0, sb * sb);
    *m = dv(g, wa * a + wb * b, wa + wb);
    *s = dv(g, 1.0, sq(g, wa + wb));
}

static inline double dot6(const double *a, const double *b) {
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3] + a[4] * b[4] + a[5] * b[5];
}
/* (I − u uᵀ) y for a unit u */
static inline void proj(const double *y, const double *u, double *o) {
    double d = y[0] * u[0] + y[1] * u[1] + y[2] * u[2] + y[3] * u[3] + y[4] * u[4] + y[5] * u[5];
    for (int i = 0; i < 6; i++) o[i] = y[i] - d * u[i];
}
/* (I − u uᵀ − b bᵀ) y for orthonormal u, b */
static inline void proj2(const double *y, const double *u, const double *b, double *o) {
    double d = y[0] * u[0] + y[1] * u[1] + y[2] * u[2] + y[3] * u[3] + y[4] * u[4] + y[5] * u[5];
    double e = y[0] * b[0] + y[1] * b[1] + y[2] * b[2] + y[3] * b[3] + y[4] * b[4] + y[5] * b[5];
    for (int i = 0; i < 6; i++) o[i] = y[i] - d * u[i] - e * b[i];
}

/* τ7 index of wheel j (FL..RR) (TAU7_OF_WHEEL; checked in rovertrac.distribution_fast) */
static const int T7[6] = {5, 0, 1, 2, 3, 4};

/* The state kernel's terms (StateScalars) that the step reads. */
typedef struct {
    double st, ct, sp, cp, ds, ss, cs, e0, e1, n41, n_left, n_right, dfa, a, thp;
    double nu_x, nu_y, nu_th, nu_s, nu_ds, nu_1, nu_2, m13, m23, cq_x, cq_y, Mr00, Mr01, Mr11, Cr0, Cr1;
    double sa, ca, F00, F01, F10, F11, ydot_x, ydot_y, w_x, w_y;
} kin_t;

/* StateKernel.__call__: fA (3.34), N̂ (3.36), Ṅ̂ η (3.7), Mr, Cr η (3.8), F (3.47), ẏ (3.21), w (3.20) */
static void kernel(const double *k, double th, double dp, double e0, double e1, kin_t *s, guard_t *g) {
    double L = k[K_L], c = k[K_C], l = k[K_LA], kk = k[K_K], r = k[K_R];
    double mt = k[K_MT], rx = k[K_RX], ry = k[K_RY], m33 = k[K_M33], Jwz = k[K_JWZ], Jwy = k[K_JWY];
    double sp = sin(dp), cp = cos(dp), st = sin(th), ct = cos(th);
    /* ackermann_terms (3.34) */
    double ds = atan2(sp, cp + kk * sp);
    double D = 1.0 + kk * (2.0 * sp * cp) + kk * kk * sp * sp;
    double dD = 2.0 * kk * (cp * cp - sp * sp) + kk * kk * (2.0 * sp * cp);
    double dfa = dv(g, 1.0, D), d2fa = dv(g, -dD, D * D);
    double ss = sin(ds), cs = cos(ds);
    /* first column of N̂ (3.36) and its δp-derivatives */
    double a = r * (L * cp + c * sp);
    double da = r * (-L * sp + c * cp);
    double thp = r * sp;
    /* fr_spin_ratio: N̂4,1 (3.36) and its derivative */
    double n41 = sp * (kk * cs + ss) + cp * cs;
    double dn41 = cp * (kk * cs + ss) + sp * (-kk * ss + cs) * dfa - sp * cs - cp * ss * dfa;
    double n_left = cp, n_right = kk * sp + cp;
    double thd = thp * e0;
    /* M̂ couplings (Appendix A) */
    double m13 = -rx * st - ry * ct;
    double m23 = rx * ct - ry * st;
    double bx = a * ct, by = a * st;
    double Mr00 = (mt * (bx * bx + by * by) + 2.0 * thp * (m13 * bx + m23 * by) + m33 * thp * thp
                   + Jwy * (n41 * n41 + 2.0 * n_left * n_left + 2.0 * n_right * n_right + 1.0)); /* (3.8) */
    double Mr01 = Jwz * thp * (dfa + 1.0);
    double Mr11 = Jwz * (dfa * dfa + 1.0);
    /* Ṅ̂ η (3.7) */
    double nu_x = (da * e1 * ct - a * st * thd) * e0;
    double nu_y = (da * e1 * st + a * ct * thd) * e0;
    double nu_th = r * cp * e1 * e0;
    double nu_s = dn41 * e1 * e0;
    double nu_ds = d2fa * e1 * e1;
    double nu_1 = -sp * e1 * e0;
    double nu_2 = (kk * cp - sp) * e1 * e0;
    /* Ĉ q̂̇ (Appendix A, corrected sign) */
    double cq_x = thd * (-rx * ct + ry * st) * thd;
    double cq_y = thd * (-rx * st - ry * ct) * thd;
    /* Cr η = N̂ᵀ (M̂ Ṅ̂ η + Ĉ q̂̇) (3.8) */
    double h_x = mt * nu_x + m13 * nu_th + cq_x;
    double h_y = mt * nu_y + m23 * nu_th + cq_y;
    double h_th = m13 * nu_x + m23 * nu_y + m33 * nu_th + Jwz * nu_ds;
    double h_ds = Jwz * (nu_th + nu_ds);
    double h_dp = Jwz * nu_th;
    double Cr0 = bx * h_x + by * h_y + thp * h_th + Jwy * (n41 * nu_s + 2.0 * n_left * nu_1 + 2.0 * n_right * nu_2);
    double Cr1 = dfa * h_ds + h_dp;
    /* F (3.47), ẏ = F η (3.21), w = Ḟ η (3.20) */
    double ph = th + dp;
    double sa = sin(ph), ca = cos(ph);
    double F00 = r * (L * ca - l * sa * sp);
    double F01 = -l * sa;
    double F10 = r * (L * sa + l * ca * sp);
    double F11 = l * ca;
    double phd = thd + e1;
    double w_x = r * (-L * sa * phd - l * (ca * phd * sp + sa * cp * e1)) * e0 + (-l * ca * phd) * e1;
    double w_y = r * (L * ca * phd + l * (-sa * phd * sp + ca * cp * e1)) * e0 + (-l * sa * phd) * e1;
    kin_t o = {st, ct, sp, cp, ds, ss, cs, e0, e1, n41, n_left, n_right, dfa, a, thp,
               nu_x, nu_y, nu_th, nu_s, nu_ds, nu_1, nu_2, m13, m23, cq_x, cq_y, Mr00, Mr01, Mr11, Cr0, Cr1,
               sa, ca, F00, F01, F10, F11, F00 * e0 + F01 * e1, F10 * e0 + F11 * e1, w_x, w_y};
    *s = o;
}

/* TractionEstimator.force_parts (ForceParts) */
typedef struct {
    double tau[7], lam0[8], n0[6], h[3], K[3][8], uh[6], v[6], gF[6], gC[6], r1[6], r2[6], iR;
} parts_t;

/* (5.14)/(6.11), (5.15), (5.23)/(6.12), (5.24), ker Br2 (5.74), (S1)-(S4) */
static void force_parts(const double *k, const kin_t *s, const double *t, double varpi, const double *gb,
                        parts_t *fp, guard_t *g) {
    double L = k[K_L], L0 = k[K_L0], c = k[K_C], Rw = k[K_RW], r = k[K_R], mt = k[K_MT], m33 = k[K_M33];
    double Jwz = k[K_JWZ], Jwy = k[K_JWY], xc = k[K_XC], yc = k[K_YC];
    double st = s->st, ct = s->ct, sp = s->sp, cp = s->cp, ss = s->ss, cs = s->cs;
    double gqx = 0.0, gqy = 0.0, gqt = 0.0, kscale = 1.0, zr = 0.0;
    if (gb) { /* gravity_terms (S1), (S3) */
        double gwx = ct * gb[0] - st * gb[1], gwy = st * gb[0] + ct * gb[1];
        gqx = mt * gwx;
        gqy = mt * gwy;
        gqt = s->m13 * gwx + s->m23 * gwy;
        kscale = dv(g, -gb[2], k[K_GU]);
        zr = k[K_ZR];
    }
    /* μ = Mr⁻¹ (Br τ − Cr η + Nᵀ Jdᵀ ϖ + Nᵀ Q_g) (5.20), (6.12), (S1) */
    double b0 = s->n41 * t[0] + s->n_left * (t[1] + t[3]) + s->n_right * (t[2] + t[4]) + t[5] - s->Cr0
                - varpi * L0 * r * sp;
    if (gb) b0 += s->a * (ct * gqx + st * gqy) + s->thp * gqt;
    double b1 = t[6] - s->Cr1;
    double det = s->Mr00 * s->Mr11 - s->Mr01 * s->Mr01;
    double mu0 = dv(g, s->Mr11 * b0 - s->Mr01 * b1, det), mu1 = dv(g, -s->Mr01 * b0 + s->Mr00 * b1, det);
    /* q̂̈ = Ṅ̂ η + N̂ μ (5.18) */
    double xdd = s->nu_x + s->a * ct * mu0;
    double ydd = s->nu_y + s->a * st * mu0;
    double thdd = s->nu_th + s->thp * mu0;
    double iR = dv(g, 1.0, Rw);
    /* Jwy ψ̈ = τ − Rw λ_long (wheel rows of (3.6)) */
    double lFL = (t[5] - Jwy * mu0) * iR;
    double lFR = (t[0] - Jwy * (s->nu_s + s->n41 * mu0)) * iR;
    double p1 = Jwy * (s->nu_1 + s->n_left * mu0);
    double p2 = Jwy * (s->nu_2 + s->n_right * mu0);
    double lCL = (t[1] - p1) * iR, lCR = (t[2] - p2) * iR, lRL = (t[3] - p1) * iR, lRR = (t[4] - p2) * iR;
    double fdx = -varpi * st, fdy = varpi * ct, fdm = -varpi * L0; /* Ĵdᵀ ϖ (4.45) */
    double Fx = mt * xdd + s->m13 * thdd + s->cq_x - fdx - gqx; /* planar rows (Assumption 5.4), (6.11)/(6.12), (S2) */
    double Fy = mt * ydd + s->m23 * thdd + s->cq_y - fdy - gqy;
    double Mo = s->m13 * xdd + s->m23 * ydd + m33 * thdd + Jwz * (s->nu_ds + s->dfa * mu1 + mu1) - fdm - gqt;
    double Fbx = ct * Fx + st * Fy, Fby = -st * Fx + ct * Fy;
    double aFL = L * sp - c * cp, aFR = L * ss + c * cs; /* θ column of Â rows 4-5 (3.33) */
    double den = L * cp + c * sp;
    double lF = dv(g, Mo - aFL * lFL - aFR * lFR - c * (-lCL + lCR - lRL + lRR), den);
    double lC = Fby - cp * lF - sp * lFL - ss * lFR;
    fp->h[0] = Fbx; /* (5.23), (6.12) */
    fp->h[1] = Fby;
    fp->h[2] = Mo - xc * Fby + yc * Fbx;
    double K[3][8] = {{-sp, 0.0, cp, cs, 1.0, 1.0, 1.0, 1.0},
                      {cp, 1.0, sp, ss, 0.0, 0.0, 0.0, 0.0},
                      {(L - xc) * cp + (c - yc) * sp, -xc, (L - xc) * sp - (c - yc) * cp, (L - xc) * ss + (c + yc) * cs,
                       -(c - yc), c + yc, -(c - yc), c + yc}}; /* (5.24) */
    memcpy(fp->K, K, sizeof K);
    double m1 = -Rw * sp * lF + cs * t[0] + t[1] + t[2] + t[3] + t[4] + cp * t[5]; /* (5.65) moments */
    double m2 = Rw * (cp * lF + lC) + ss * t[0] + sp * t[5] + Rw * varpi;      /* (5.66), §6.3 */
    double lam0[8] = {lF, lC, lFL, lFR, lCL, lCR, lRL, lRR}; /* (5.14), (6.11) */
    memcpy(fp->lam0, lam0, sizeof lam0);
    double kl[6];
    for (int i = 0; i < 6; i++) kl[i] = k[K_KL0 + i];
    if (gb) {
        m1 += zr * Fbx; /* (S4) */
        m2 += zr * Fby;
        for (int i = 0; i < 6; i++) kl[i] = kscale * kl[i]; /* (S3) */
    }
    for (int i = 0; i < 6; i++) fp->n0[i] = kl[i] - (k[K_PA0 + i] * m1 + k[K_PB0 + i] * m2); /* (5.15) */
    /* W (5.74): Householder reflector of u ∝ Br2 row 0 (wheel part), τ7 order */
    double n41 = s->n41, w1 = s->n_left, w2 = s->n_right;
    double nu_ = sq(g, n41 * n41 + w1 * w1 + w2 * w2 + w1 * w1 + w2 * w2 + 1.0);
    fp->uh[0] = dv(g, n41, nu_);
    fp->uh[1] = dv(g, w1, nu_);
    fp->uh[2] = dv(g, w2, nu_);
    fp->uh[3] = dv(g, w1, nu_);
    fp->uh[4] = dv(g, w2, nu_);
    fp->uh[5] = dv(g, 1.0, nu_);
    memcpy(fp->v, fp->uh, sizeof fp->v);
    fp->v[0] += fp->v[0] >= 0.0 ? 1.0 : -1.0;
    /* ∂λ/∂τ and ∂(m1, m2)/∂τ on the wheel torques [FR CL CR RL RR FL] */
    double ciRd = dv(g, c * iR, den);
    double *gF = fp->gF, *gC = fp->gC;
    gF[0] = dv(g, -(aFR * iR), den);
    gF[1] = ciRd;
    gF[2] = -ciRd;
    gF[3] = ciRd;
    gF[4] = -ciRd;
    gF[5] = dv(g, -(aFL * iR), den);
    gC[0] = -cp * gF[0] - ss * iR;
    for (int i = 1; i < 5; i++) gC[i] = -cp * gF[i];
    gC[5] = -cp * gF[5] - sp * iR;
    double Rsp = -Rw * sp;
    fp->r1[0] = Rsp * gF[0] + cs;
    for (int i = 1; i < 5; i++) fp->r1[i] = Rsp * gF[i] + 1.0;
    fp->r1[5] = Rsp * gF[5] + cp;
    fp->r2[0] = Rw * (cp * gF[0] + gC[0]) + ss;
    for (int i = 1; i < 5; i++) fp->r2[i] = Rw * (cp * gF[i] + gC[i]);
    fp->r2[5] = Rw * (cp * gF[5] + gC[5]) + sp;
    memcpy(fp->tau, t, 7 * sizeof(double));
    fp->iR = iR;
}

/* TractionEstimator.forces_at: [τ (7); λ (8); n (6)] at τ∥ + Δ */
static void forces_at(const double *k, const parts_t *fp, const double *d, double *z) {
    double iR = fp->iR;
    const double *t = fp->tau, *lam0 = fp->lam0, *gF = fp->gF, *gC = fp->gC, *r1 = fp->r1, *r2 = fp->r2;
    double m1 = r1[0] * d[0] + r1[1] * d[1] + r1[2] * d[2] + r1[3] * d[3] + r1[4] * d[4] + r1[5] * d[5];
    double m2 = r2[0] * d[0] + r2[1] * d[1] + r2[2] * d[2] + r2[3] * d[3] + r2[4] * d[4] + r2[5] * d[5];
    for (int i = 0; i < 6; i++) z[i] = t[i] + d[i];
    z[6] = t[6];
    z[7] = lam0[0] + (gF[0] * d[0] + gF[1] * d[1] + gF[2] * d[2] + gF[3] * d[3] + gF[4] * d[4] + gF[5] * d[5]);
    z[8] = lam0[1] + (gC[0] * d[0] + gC[1] * d[1] + gC[2] * d[2] + gC[3] * d[3] + gC[4] * d[4] + gC[5] * d[5]);
    z[9] = lam0[2] + d[5] * iR; /* FL FR CL CR RL RR */
    z[10] = lam0[3] + d[0] * iR;
    z[11] = lam0[4] + d[1] * iR;
    z[12] = lam0[5] + d[2] * iR;
    z[13] = lam0[6] + d[3] * iR;
    z[14] = lam0[7] + d[4] * iR;
    for (int i = 0; i < 6; i++) z[15 + i] = fp->n0[i] - (k[K_PA0 + i] * m1 + k[K_PB0 + i] * m2);
}

/* _cholesky_solve: lower Cholesky as LAPACK dpotrf decides, the pivot-ratio test, G⁻¹ r.
 * Returns 0 (rank-deficient) or 1 with y filled. G is m x m row-major, m <= 6. */
static int cholesky_solve(const double *k, const double *G, const double *r, int m, double *y) {
    double kr = k[K_KILL_RTOL];
    if (m == 1) {
        if (!(G[0] > 0.0)) return 0;
        y[0] = r[0] / G[0];
        return 1;
    }
    if (m == 2) {
        double g00 = G[0];
        if (!(g00 > 0.0)) return 0;
        double l00 = sqrt(g00);
        double l10 = G[2] / l00;
        double s1 = G[3] - l10 * l10;
        if (!(s1 > 0.0)) return 0;
        double l11 = sqrt(s1);
        if (fmin(l00, l11) <= kr * fmax(l00, l11)) return 0;
        double z0 = r[0] / l00;
        double z1 = (r[1] - l10 * z0) / l11;
        double y1 = z1 / l11;
        y[0] = (z0 - l10 * y1) / l00;
        y[1] = y1;
        return 1;
    }
    double Lm[6][6] = {{0}};
    for (int j = 0; j < m; j++) {
        double s = G[j * m + j];
        for (int q = 0; q < j; q++) s -= Lm[j][q] * Lm[j][q];
        if (!(s > 0.0)) return 0;
        Lm[j][j] = sqrt(s);
        for (int i = j + 1; i < m; i++) {
            double t = G[i * m + j];
            for (int q = 0; q < j; q++) t -= Lm[i][q] * Lm[j][q];
            Lm[i][j] = t / Lm[j][j];
        }
    }
    double mn = Lm[0][0], mx = Lm[0][0];
    for (int j = 1; j < m; j++) { /* Python's min/max of positive floats */
        if (Lm[j][j] < mn) mn = Lm[j][j];
        if (Lm[j][j] > mx) mx = Lm[j][j];
    }
    if (mn <= kr * mx) return 0;
    for (int i = 0; i < m; i++) { /* L z = r */
        double t = r[i];
        for (int q = 0; q < i; q++) t -= Lm[i][q] * y[q];
        y[i] = t / Lm[i][i];
    }
    for (int i = m - 1; i >= 0; i--) { /* Lᵀ y = z */
        double t = y[i];
        for (int q = i + 1; q < m; q++) t -= Lm[q][i] * y[q];
        y[i] = t / Lm[i][i];
    }
    return 1;
}

typedef struct {
    int killed[6], nkilled, iterations, fallback, ok;
} fight_t;

static void sort_ints(int *a, int n) {
    for (int i = 1; i < n; i++)
        for (int j = i; j > 0 && a[j - 1] > a[j]; j--) { int t = a[j]; a[j] = a[j - 1]; a[j - 1] = t; }
}

/* _fight: (5.34)-(5.41), Fig. 5.2, in Δ (τ7 wheel order); d_out = δ when ok. */
static void fight(const double *k, const double *kf, const double *base, const double *d_opt, const double *uh,
                  const double *bh, double iR, double eps, int n, double *d_out, fight_t *f) {
    double d[6];
    memcpy(d, d_opt, sizeof d);
    double iR2 = iR * iR;
    f->nkilled = 0;
    f->fallback = FB_NONE;
    f->ok = 0;
    for (int it = 1; it < 8; it++) {
        double c[6];
        for (int i = 0; i < 6; i++) c[i] = kf[i] * (base[i] + d[i] * iR); /* (5.36) */
        f->iterations = it;
        if (c[0] >= eps && c[1] >= eps && c[2] >= eps && c[3] >= eps && c[4] >= eps && c[5] >= eps) {
            memcpy(d_out, d, sizeof d);
            f->ok = 1;
            return;
        }
        int nnew = 0;
        for (int j = 0; j < 6; j++) { /* wheel order, as the reference */
            int seen = 0;
            for (int q = 0; q < f->nkilled; q++) seen |= f->killed[q] == j;
            if (c[T7[j]] < eps && !seen) { f->killed[f->nkilled + nnew] = j; nnew++; }
        }
        if (!nnew) {
            memcpy(d_out, d, sizeof d);
            f->ok = 1;
            return;
        }
        f->nkilled += nnew;
        int m = f->nkilled;
        if (m >= n) { /* Remark 5.5 */
            sort_ints(f->killed, m);
            f->fallback = FB_OVER;
            return;
        }
        double e[6] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
        if (m == 1) {
            int i = T7[f->killed[0]];
            double gg = iR2 * (1.0 - uh[i] * uh[i] - (bh ? bh[i] * bh[i] : 0.0));
            if (!(gg > 0.0)) {
                sort_ints(f->killed, m);
                f->fallback = FB_KILL_RANK;
                return;
            }
            e[i] = (base[i] + d_opt[i] * iR) / gg * iR;
        } else if (m == 2) {
            int i = T7[f->killed[0]], j = T7[f->killed[1]];
            double bi = bh ? bh[i] : 0.0, bj = bh ? bh[j] : 0.0;
            double G[4] = {iR2 * (1.0 - uh[i] * uh[i] - bi * bi), iR2 * (-uh[i] * uh[j] - bi * bj),
                           iR2 * (-uh[j] * uh[i] - bj * bi), iR2 * (1.0 - uh[j] * uh[j] - bj * bj)};
            double rr[2] = {base[i] + d_opt[i] * iR, base[j] + d_opt[j] * iR}, y[2];
            if (!cholesky_solve(k, G, rr, 2, y)) {
                sort_ints(f->killed, m);
                f->fallback = FB_KILL_RANK;
                return;
            }
            e[i] = y[0] * iR;
            e[j] = y[1] * iR;
        } else {
            int idx[6];
            double G[36], rr[6], y[6];
            for (int q = 0; q < m; q++) idx[q] = T7[f->killed[q]];
            for (int p = 0; p < m; p++)
                for (int q = 0; q < m; q++) {
                    int a = idx[p], b = idx[q];
                    G[p * m + q] = bh ? iR2 * ((a == b ? 1.0 : 0.0) - uh[a] * uh[b] - bh[a] * bh[b])
                                      : iR2 * ((a == b ? 1.0 : 0.0) - uh[a] * uh[b]);
                }
            for (int q = 0; q < m; q++) rr[q] = base[idx[q]] + d_opt[idx[q]] * iR;
            if (!cholesky_solve(k, G, rr, m, y)) {
                sort_ints(f->killed, m);
                f->fallback = FB_KILL_RANK;
                return;
            }
            for (int q = 0; q < m; q++) e[idx[q]] = y[q] * iR;
        }
        double pe[6];
        if (bh) proj2(e, uh, bh, pe);
        else proj(e, uh, pe);
        for (int i = 0; i < 6; i++) d[i] = d_opt[i] - pe[i]; /* (5.38)-(5.41) */
    }
    sort_ints(f->killed, f->nkilled);
    f->iterations = 8;
    f->fallback = FB_NO_CONV;
}

typedef struct {
    double d[6], ta[5], cost;
    int mode, fallback, ranks, rank, iterations, nkilled, killed[6];
} alloc_t;

/* allocate_optimal_fast: the thesis optimum (§5.3) from the force parts; RC_STRUCTURE where
 * the reference returns None. */
static int allocate_optimal(const double *k, const parts_t *fp, double delta_p, double delta_s, alloc_t *o,
                            guard_t *g) {
    const double *uh = fp->uh, *fd = k + K_FD0;
    double iR = fp->iR, e[6];
    proj(fp->r1, uh, e); /* fact 2 */
    const double *r2 = fp->r2;
    if (!(sqrt(dot6(e, e)) <= k[K_DN_RTOL] * (1.0 + sqrt(dot6(fp->r1, fp->r1)))
          && fabs(r2[0]) + fabs(r2[1]) + fabs(r2[2]) + fabs(r2[3]) + fabs(r2[4]) + fabs(r2[5]) <= k[K_DN_RTOL]))
        return RC_STRUCTURE;
    const double *lam0 = fp->lam0, *n0 = fp->n0;
    double h0 = fp->h[0], h1 = fp->h[1], h2 = fp->h[2];
    const double *K0 = fp->K[0], *K1 = fp->K[1], *K2 = fp->K[2];
    double Rw = dv(g, 1.0, iR);
    double lt[6] = {lam0[3], lam0[4], lam0[5], lam0[6], lam0[7], lam0[2]}; /* λ_long at τ∥ */
    double nt[6] = {fd[3] * n0[5], fd[4] * n0[0], fd[5] * n0[1], fd[6] * n0[2], fd[7] * n0[3], fd[2] * n0[4]};
    double eps = k[K_EPS_FIGHT];
    double d[6];
    fight_t f;
    memset(o, 0, sizeof *o);
    if (fabs(delta_p) < k[K_STEER_THRESHOLD]) { /* straight (5.27)-(5.41) */
        o->mode = MODE_STRAIGHT;
        double xi = h0 >= 0.0 ? 1.0 : -1.0; /* (5.28) */
        double pf[6], q[6], d_opt[6], kf[6];
        for (int i = 0; i < 6; i++) pf[i] = nt[i] - xi * lt[i]; /* (5.31) */
        double c = xi * Rw;
        for (int i = 0; i < 6; i++) q[i] = c * pf[i];
        proj(q, uh, d_opt); /* (5.33) */
        static const int KI[6] = {3, 4, 5, 6, 7, 2};
        for (int i = 0; i < 6; i++) kf[i] = h0 * K0[KI[i]] + h1 * K1[KI[i]] + h2 * K2[KI[i]]; /* h · K_i */
        fight(k, kf, lt, d_opt, uh, NULL, iR, eps, 5, d, &f);
        o->ranks = RANKS_QF;
        o->nkilled = f.nkilled;
        memcpy(o->killed, f.killed, sizeof f.killed);
        o->iterations = f.iterations;
        if (!f.ok) { /* Remark 5.5: τa = 0 */
            o->fallback = f.fallback;
            o->cost = 0.5 * dot6(pf, pf);
            return RC_OK;
        }
        double cc = xi * iR, res[6];
        for (int i = 0; i < 6; i++) res[i] = pf[i] - cc * d[i];
        o->cost = 0.5 * dot6(res, res);
    } else { /* curve (5.42)-(5.60) */
        o->mode = MODE_CURVE;
        double sp = sin(delta_p), cp = cos(delta_p), ss = sin(delta_s);
        double xi_l = h1 >= 0.0 ? 1.0 : -1.0; /* (5.47) */
        double u0 = k[K_UPS0], u1 = k[K_UPS1];
        double lat0 = cp * lam0[0] + sp * lam0[2] + ss * lam0[3]; /* Υl,0 λ (5.76) */
        double lw = k[K_LN_LAT];                                   /* Ln lateral entries (5.73) */
        double pl0 = cp * fd[0] * (lw * (n0[4] + n0[5])) + sp * fd[2] * n0[4] + ss * fd[3] * n0[5] - xi_l * lat0; /* (5.50) */
        double pl1 = fd[1] * (lw * (n0[0] + n0[1])) - xi_l * lam0[1];
        double pl2 = u0 * lat0 + u1 * lam0[1] - h2; /* κ = [O; h3] (5.46) */
        double su = sq(g, k[K_UPSILON]);
        double a2 = su * (u1 - u0);
        double b[6];
        proj(fp->gC, uh, b);
        double aa = 2.0 + a2 * a2, bb = dot6(b, b);
        double sig = sqrt(aa) * sqrt(bb); /* the one singular value of Λ^½ Ql */
        int rank = (sig > k[K_SVD_RTOL] * sig && sig > k[K_SVD_ATOL]) ? 1 : 0;
        o->rank = rank;
        o->ranks = RANKS_QL;
        double d_l[6] = {0, 0, 0, 0, 0, 0}, bhv[6];
        const double *bh = NULL;
        if (rank == 1) {
            double coef = dv(g, -(xi_l * pl0 - xi_l * pl1 + a2 * su * pl2), aa * bb); /* (5.53) */
            for (int i = 0; i < 6; i++) d_l[i] = coef * b[i];
            double bn = sqrt(bb);
            for (int i = 0; i < 6; i++) bhv[i] = dv(g, b[i], bn);
            bh = bhv;
        }
        double lam_lF = lam0[0] + dot6(fp->gF, d_l);
        double lam_lC = lam0[1] + dot6(fp->gC, d_l);
        double ll[6];
        for (int i = 0; i < 6; i++) ll[i] = lt[i] + d_l[i] * iR; /* λ_long at τl∥ */
        double lb0 = cp * lam_lF + sp * ll[5] + ss * ll[0], lb1 = lam_lC; /* (5.54) */
        if ((xi_l * lb0 < 0.0 || xi_l * lb1 < 0.0) && fabs(h1) > 0.0) { /* Remark 5.7 -> pinv */
            o->fallback = FB_LAT_FIGHT;
            o->cost = NAN;
            return RC_OK;
        }
        double g0 = cp * lb0, g2 = sp * lb0, g3 = ss * lb0; /* Υlᵀ λlb */
        double hl0 = h0 - (K0[0] * g0 + K0[1] * lb1 + K0[2] * g2 + K0[3] * g3); /* (5.55) */
        double hl2 = h2 - (K2[0] * g0 + K2[1] * lb1 + K2[2] * g2 + K2[3] * g3);
        double s2 = hl2 >= 0.0 ? 1.0 : -1.0, s0 = hl0 >= 0.0 ? 1.0 : -1.0;
        static const int KI[6] = {3, 4, 5, 6, 7, 2};
        double xi[6], pfl[6], gg[6], d_opt[6], kf[6];
        for (int i = 0; i < 6; i++) { /* Ξfl by the sign of each moment arm, else by hl1 */
            double arm = K2[KI[i]];
            xi[i] = fabs(arm) > 1e-9 ? (arm * s2 >= 0.0 ? 1.0 : -1.0) : s0;
        }
        o->ranks = RANKS_QL_QFL;
        for (int i = 0; i < 6; i++) pfl[i] = nt[i] - xi[i] * ll[i]; /* (5.58) */
        for (int i = 0; i < 6; i++) gg[i] = Rw * xi[i] * pfl[i];
        if (bh) proj2(gg, uh, bh, d_opt); /* (5.60) in ker Q'l */
        else proj(gg, uh, d_opt);
        for (int i = 0; i < 6; i++) kf[i] = hl0 * K0[KI[i]] + hl2 * K2[KI[i]]; /* h_c = (hl1, 0, hl3) */
        double dd[6];
        fight(k, kf, ll, d_opt, uh, bh, iR, eps, 5 - rank, dd, &f);
        o->nkilled = f.nkilled;
        memcpy(o->killed, f.killed, sizeof f.killed);
        o->iterations = f.iterations;
        if (!f.ok) { /* Remark 5.7 */
            o->fallback = f.fallback;
            o->cost = NAN;
            return RC_OK;
        }
        double res[6];
        for (int i = 0; i < 6; i++) res[i] = pfl[i] - xi[i] * dd[i] * iR;
        for (int i = 0; i < 6; i++) d[i] = d_l[i] + dd[i];
        o->cost = 0.5 * dot6(res, res);
    }
    /* tau_a_of_delta: τa = Wᵀ Δ */
    const double *v = fp->v;
    double c = dv(g, 2.0 * dot6(v, d), dot6(v, v));
    for (int i = 0; i < 5; i++) o->ta[i] = d[i + 1] - c * v[i + 1];
    if (!isfinite(o->ta[0] + o->ta[1] + o->ta[2] + o->ta[3] + o->ta[4])) return RC_NUMERIC;
    memcpy(o->d, d, sizeof d);
    return RC_OK;
}

static inline double floor_at(double nf, double x) { return nf > x ? nf : x; }

/* The sensor estimators (rovertrac.force_sensing; traction_step's `sensor` branch): the filters
 * (F1) advanced by the measurement, (S1)-(S2) and (W1) with their σ (wheel_estimates), then
 * corrected_parts: λ0 / n0 of the force parts replaced, before the allocator, by the form's
 * estimates (wheel-dynamics: (W1) longitudinal; suspension: (S1) normal; fused: both as weighted
 * means with the model's, and the lateral balance). Wheel arrays FL..RR; so (the outputs): the
 * new derivatives and the σ of the records (NaN where the estimate is the model's). */
static void sensor_estimates(const double *k, const kin_t *s, parts_t *fp, const double *si, double *so,
                             guard_t *g) {
    int form = (int)k[K_SENSOR];
    double dt = k[K_DT], a = k[K_A_F1];
    /* sensing_update: (F1) on wheel rate, suspension rate and gyro; zeros before the first sample */
    double wd[6], sdd[6], gd[3];
    if (si[SI_SSTARTED] != 0.0) {
        for (int j = 0; j < 6; j++) {
            wd[j] = a * si[SI_PWD0 + j] + (1.0 - a) * (si[SI_WR0 + j] - si[SI_PW0 + j]) / dt;    /* (F1) */
            sdd[j] = a * si[SI_PSDD0 + j] + (1.0 - a) * (si[SI_SR0 + j] - si[SI_PSR0 + j]) / dt; /* (F1) */
        }
        for (int j = 0; j < 3; j++) gd[j] = a * si[SI_PGD0 + j] + (1.0 - a) * (si[SI_GY0 + j] - si[SI_PG0 + j]) / dt;
    } else {
        for (int j = 0; j < 6; j++) wd[j] = sdd[j] = 0.0;
        for (int j = 0; j < 3; j++) gd[j] = 0.0;
    }
    /* wheel_estimates: (S1)-(S2) and (W1) at the delivered torque, with σ */
    double Jwy = k[K_S_JWY], Rw = k[K_S_RW], mw = k[K_S_MW];
    double wx = si[SI_GY0], wy = si[SI_GY1], wz = si[SI_GY2], ax = gd[0], ay = gd[1];
    double Fz[6], sig_n[6], lmeas[6];
    for (int j = 0; j < 6; j++) {
        double x = k[K_WX0 + j], y = k[K_WY0 + j];
        double fz = si[SI_AC2] + (ax * y - ay * x) + wz * (wx * x + wy * y); /* (S2) */
        Fz[j] = k[K_KS0 + j] * si[SI_SU0 + j] + k[K_CS0 + j] * si[SI_SR0 + j] + mw * (fz + sdd[j]); /* (S1) */
        double tf = k[K_S_TILT] * Fz[j];
        sig_n[j] = sq(g, k[K_VS0 + j] + tf * tf); /* σ_s: the sensor noise through (S1), the tilt term */
        lmeas[j] = (si[SI_WT0 + j] - Jwy * wd[j]) / Rw; /* (W1) at the measured torque */
    }
    /* corrected_parts */
    double sn[6], sl[8];
    for (int j = 0; j < 6; j++) sn[j] = NAN;
    for (int j = 0; j < 8; j++) sl[j] = NAN;
    double tm = k[K_TAU_MAX], tw[6];
    for (int j = 0; j < 6; j++) { /* τ∥ FL..RR, clipped to what the motors will deliver (min(tm, max(−tm, x))) */
        double x = fp->tau[T7[j]];
        x = x > -tm ? x : -tm;
        tw[j] = x < tm ? x : tm;
    }
    if (form == FORM_WHEEL_DYNAMICS || form == FORM_FUSED) {
        for (int j = 0; j < 6; j++) {
            double Ft = (tw[j] - Jwy * wd[j]) / Rw; /* (W1) at the torque of the estimate */
            if (form == FORM_FUSED) {
                wmean(g, Ft, k[K_SGT0 + j], fp->lam0[2 + j], k[K_SM_LONG], &fp->lam0[2 + j], &sl[2 + j]);
            } else {
                fp->lam0[2 + j] = Ft;
                sl[2 + j] = k[K_SGT0 + j];
            }
        }
    }
    static const int NW[6] = {4, 5, 0, 1, 2, 3}; /* wheel j's index in n (5.72) */
    if (form == FORM_SUSPENSION || form == FORM_FUSED) {
        for (int j = 0; j < 6; j++) {
            int i = NW[j];
            if (form == FORM_FUSED) {
                wmean(g, Fz[j], sig_n[j], fp->n0[i], k[K_SM_NORMAL], &fp->n0[i], &sn[j]);
            } else {
                fp->n0[i] = Fz[j];
                sn[j] = sig_n[j];
            }
        }
    }
    if (form == FORM_FUSED) {
        /* balance_lateral: the planar balance with the measured ground wrench m_t f_b and yaw
         * moment M_o = m33 ψ̈ + (rx f_y − ry f_x), the axle forces from (W1) at the measured torque */
        double L = k[K_L], c = k[K_C], mt = k[K_MT], rx = k[K_RX], ry = k[K_RY], m33 = k[K_M33];
        double sp = s->sp, cp = s->cp, ss = s->ss, cs = s->cs;
        double fx = si[SI_AC0], fy = si[SI_AC1];
        double Fby = mt * fy;
        double Mo = m33 * gd[2] + rx * fy - ry * fx;
        double lFL = lmeas[0], lFR = lmeas[1], lCL = lmeas[2], lCR = lmeas[3], lRL = lmeas[4], lRR = lmeas[5];
        double aFL = L * sp - c * cp, aFR = L * ss + c * cs;
        double den = L * cp + c * sp;
        double lF = dv(g, Mo - aFL * lFL - aFR * lFR - c * (-lCL + lCR - lRL + lRR), den);
        double lC = Fby - cp * lF - sp * lFL - ss * lFR;
        const double *sg = k + K_SGT0;
        /* σF, σC: SM2 = σ_M², CCSG = c² Σ σ_long,rear/centre² (constants) */
        double sF = dv(g, sq(g, k[K_SM2] + py_sq(g, aFL * sg[0]) + py_sq(g, aFR * sg[1]) + k[K_CCSG]), fabs(den));
        double sC = sq(g, k[K_MTSA2] + py_sq(g, cp * sF) + py_sq(g, sp * sg[0]) + py_sq(g, ss * sg[1]));
        /* the model's ∂λ_lat/∂τ times (the estimate's torque − the delivered one) */
        double tF[6], tC[6];
        for (int j = 0; j < 6; j++) {
            double dtau = tw[j] - si[SI_WT0 + j];
            tF[j] = fp->gF[T7[j]] * dtau;
            tC[j] = fp->gC[T7[j]] * dtau;
        }
        int nm = k[K_PYSUM_NEUMAIER] != 0.0;
        lF += py_sum(nm, tF, 6);
        lC += py_sum(nm, tC, 6);
        wmean(g, lF, sF, fp->lam0[0], k[K_SM_LAT], &fp->lam0[0], &sl[0]);
        wmean(g, lC, sC, fp->lam0[1], k[K_SM_LAT], &fp->lam0[1], &sl[1]);
    }
    memcpy(so + SA_WD0, wd, sizeof wd);
    memcpy(so + SA_SDD0, sdd, sizeof sdd);
    memcpy(so + SA_GD0, gd, sizeof gd);
    memcpy(so + SA_SN0, sn, sizeof sn);
    memcpy(so + SA_SL0, sl, sizeof sl);
}

/* One control step (Controller._step_reference with the traction hook, 7 inputs, θ = yaw).
 * k: constants, off: record offsets (N_F, into rec), in: inputs, rec: the controller record
 * then the traction record, aux: N_A outputs; si, so: the sensor estimators' N_SI inputs and
 * N_SA outputs (read and written only when SENSOR != 0). Returns RC_OK or the reason to use
 * the reference. */
int rc_step(const double *k, const int *off, const double *in, double *rec, double *aux, const double *si,
            double *so) {
    guard_t g = {0};
    int sensor = k[K_SENSOR] != 0.0;
    for (int i = 0; i < N_I; i++)
        if (!isfinite(in[i])) return RC_NUMERIC;
    if (sensor)
        for (int i = 0; i < N_SI; i++)
            if (!isfinite(si[i])) return RC_NUMERIC;
    double dt = k[K_DT];
    /* Q1 state with ψ1, ψ2 shifted so that (3.41) gives the yaw */
    double psi1 = in[I_WA2], psi2 = in[I_WA3];
    double th = in[I_YAW];
    double mean = 0.5 * (psi1 + psi2), half = k[K_C_RW] * th;
    psi1 = mean - half;
    psi2 = mean + half;
    double dp = in[I_DP], e0 = in[I_E0], e1 = in[I_E1], xb = in[I_XB], yb = in[I_YB];
    kin_t s;
    kernel(k, th, dp, e0, e1, &s, &g);
    double L = k[K_L], c = k[K_C], l = k[K_LA];
    double y0 = xb + L * s.ct - c * s.st + l * s.ca; /* (3.46) */
    double y1 = yb + L * s.st + c * s.ct + l * s.sa;
    double yd0 = in[I_YD0], yd1 = in[I_YD1], yvd0 = in[I_YVD0], yvd1 = in[I_YVD1];
    double yad0 = in[I_YAD0], yad1 = in[I_YAD1];
    double ee0 = y0 - yd0, ee1 = y1 - yd1;               /* e = y − y_d */
    double ed0 = s.ydot_x - yvd0, ed1 = s.ydot_y - yvd1; /* ė = F η − ẏ_d (3.21) */
    /* tracking law (4.23), (4.26), (4.39), (4.46) */
    const double *ki = k + K_KI0, *kp = k + K_KP0, *kd = k + K_KD0;
    double a1 = in[I_IA0], a2 = in[I_IA1], b1 = in[I_IB0], b2 = in[I_IB1];
    double ve0 = -(ki[0] * a1 + ki[1] * a2 + kp[0] * ee0 + kp[1] * ee1 + kd[0] * ed0 + kd[1] * ed1); /* (4.23) */
    double ve1 = -(ki[2] * a1 + ki[3] * a2 + kp[2] * ee0 + kp[3] * ee1 + kd[2] * ed0 + kd[3] * ed1);
    double vs0 = 0.0, vs1 = 0.0;
    if (k[K_ORS] != 0.0) {
        double s1 = ed0 + kd[0] * ee0 + kd[1] * ee1 + kp[0] * a1 + kp[1] * a2 + ki[0] * b1 + ki[1] * b2; /* (4.26) */
        double s2 = ed1 + kd[2] * ee0 + kd[3] * ee1 + kp[2] * a1 + kp[3] * a2 + ki[2] * b1 + ki[3] * b2;
        double nv = sqrt(ve0 * ve0 + ve1 * ve1), ep1 = k[K_EPS1], sqrt2 = k[K_SQRT2];
        double alpha = dv(&g, (sqrt2 + ep1) * (nv + k[K_EPS2]) + nv, 1.0 - ep1); /* (4.27) */
        double k0 = dv(&g, ep1, 1.0 - ep1);                                     /* (4.28) */
        double beta = dv(&g, alpha, 1.0 - sqrt2 * k0) + k[K_BETA0];              /* (4.46) */
        double kk = k[K_KAPPA];
        vs0 = -beta * ((-kk < s1 && s1 < kk) ? dv(&g, s1, kk) : (s1 >= kk ? 1.0 : -1.0)); /* (4.39) */
        vs1 = -beta * ((-kk < s2 && s2 < kk) ? dv(&g, s2, kk) : (s2 >= kk ? 1.0 : -1.0));
    }
    double h = dt;
    double na1 = a1 + h * ee0, na2 = a2 + h * ee1;
    double nb1 = b1 + h * a1 + 0.5 * h * h * ee0, nb2 = b2 + h * a2 + 0.5 * h * h * ee1;
    double v0 = ve0 + vs0, v1 = ve1 + vs1; /* (4.14) */
    double u0 = yad0 + v0, u1 = yad1 + v1; /* (3.30) */
    /* FastLinearizer.from_state: μ (3.23), u_f (3.12), τ∥ (5.8) */
    double det = s.F00 * s.F11 - s.F01 * s.F10;
    double r0 = u0 - s.w_x, r1 = u1 - s.w_y;
    double mu0 = dv(&g, s.F11 * r0 - s.F01 * r1, det);
    double mu1 = dv(&g, -s.F10 * r0 + s.F00 * r1, det);
    double uf0 = s.Cr0 + s.Mr00 * mu0 + s.Mr01 * mu1;
    double uf1 = s.Cr1 + s.Mr01 * mu0 + s.Mr11 * mu1;
    double n41 = s.n41, nl = s.n_left, nr = s.n_right;
    double a0 = dv(&g, uf0, n41 * n41 + 2.0 * nl * nl + 2.0 * nr * nr + 1.0);
    double tp[7] = {n41 * a0, nl * a0, nr * a0, nl * a0, nr * a0, a0, uf1}; /* τ7 (Remark 5.8) */

    /* ---- traction hook (Prop. 6.1) ---- */
    double gbv[3], *gb = NULL;
    if (k[K_ATTITUDE] != 0.0) { /* gravity_in_body (S1)-(S4) */
        double gu = k[K_GU], cb = cos(in[I_PITCH]);
        gbv[0] = gu * sin(in[I_PITCH]);
        gbv[1] = -gu * sin(in[I_ROLL]) * cb;
        gbv[2] = -gu * cos(in[I_ROLL]) * cb;
        gb = gbv;
    }
    double varpi = 0.0, guard = 0.0, dh0 = 0.0, dh1 = 0.0;
    double nz0 = in[I_OZ0], nz1 = in[I_OZ1], nf0 = in[I_OF0], nf1 = in[I_OF1];
    if (k[K_OBSERVER] != 0.0) { /* (6.3)-(6.4), lagged input, on (ė, v) of (6.2) */
        double Ko = k[K_KO], z0, z1, f0, f1;
        if (in[I_OSTARTED] != 0.0) {
            z0 = in[I_OZ0]; z1 = in[I_OZ1]; f0 = in[I_OF0]; f1 = in[I_OF1];
        } else { /* start at d̂ = 0 */
            z0 = ed0 - dv(&g, v0, Ko); z1 = ed1 - dv(&g, v1, Ko); f0 = v0; f1 = v1;
        }
        double h0 = Ko * (ed0 - z0), h1 = Ko * (ed1 - z1); /* (6.4) */
        double aK = dt * Ko;
        nz0 = z0 + dt * h0; nz1 = z1 + dt * h1; /* (6.3) */
        nf0 = f0 + aK * (v0 - f0); nf1 = f1 + aK * (v1 - f1);
        dh0 = h0 - f0; dh1 = h1 - f1;
        /* Pd (6.9) = F Mr⁻¹ Nᵀ Jᵀ Ĵdᵀ, ϖ̂ (6.10) with the guard of Remark 6.2 */
        double g0 = -k[K_L0] * k[K_R] * s.sp;
        double dm = s.Mr00 * s.Mr11 - s.Mr01 * s.Mr01;
        double zz0 = dv(&g, s.Mr11 * g0, dm), zz1 = dv(&g, -s.Mr01 * g0, dm);
        double p0 = s.F00 * zz0 + s.F01 * zz1, p1 = s.F10 * zz0 + s.F11 * zz1;
        double sv = sqrt(p0 * p0 + p1 * p1); /* ‖Pd‖ */
        if (!(sv > k[K_PD_SV_TOL])) {
            guard = 1.0;
        } else {
            varpi = dv(&g, p0 * dh0 + p1 * dh1, sv * sv);
        }
    }
    parts_t fp;
    force_parts(k, &s, tp, varpi, gb, &fp, &g);
    double sout[N_SA];
    if (sensor) sensor_estimates(k, &s, &fp, si, sout, &g); /* λ0 / n0 of the sensor estimators */
    double t7[7], lam[8], n[6], ta[5] = {0, 0, 0, 0, 0}, tn[7] = {0, 0, 0, 0, 0, 0, 0};
    alloc_t al;
    memset(&al, 0, sizeof al);
    al.mode = MODE_PINV;
    al.cost = NAN;
    if (k[K_OPTIMAL] != 0.0) {
        int rc = allocate_optimal(k, &fp, dp, s.ds, &al, &g);
        if (rc != RC_OK) return rc;
        double z[21];
        forces_at(k, &fp, al.d, z);
        memcpy(ta, al.ta, sizeof ta);
        memcpy(tn, al.d, 6 * sizeof(double));
        memcpy(t7, z, sizeof t7);
        memcpy(lam, z + 7, sizeof lam);
        memcpy(n, z + 15, sizeof n);
    } else { /* pinv: τa = 0, λ = λ0, n = n0 */
        memcpy(t7, fp.tau, sizeof t7);
        memcpy(lam, fp.lam0, sizeof lam);
        memcpy(n, fp.n0, sizeof n);
    }
    /* ratios λ_i / (f_i n'_i) (5.16), n' = Ln n (5.73) physical, floored at n_floor */
    double nf = k[K_N_FLOOR];
    const double *fd = k + K_FD0;
    double np0 = n[4] + n[5], np1 = n[0] + n[1];
    double ratios[8] = {dv(&g, lam[0], fd[0] * floor_at(nf, np0)), dv(&g, lam[1], fd[1] * floor_at(nf, np1)),
                        dv(&g, lam[2], fd[2] * floor_at(nf, n[4])), dv(&g, lam[3], fd[3] * floor_at(nf, n[5])),
                        dv(&g, lam[4], fd[4] * floor_at(nf, n[0])), dv(&g, lam[5], fd[5] * floor_at(nf, n[1])),
                        dv(&g, lam[6], fd[6] * floor_at(nf, n[2])), dv(&g, lam[7], fd[7] * floor_at(nf, n[3]))};
    double peak = fabs(ratios[0]);
    for (int i = 1; i < 8; i++)
        if (fabs(ratios[i]) > peak) peak = fabs(ratios[i]);
    /* ---- the controller's torques ---- */
    double wheels[6], steer[2] = {t7[6], 0.0};
    for (int j = 0; j < 6; j++) wheels[j] = t7[T7[j]];
    double sat = 0.0, lim = k[K_LIM];
    double mx = fabs(wheels[0]);
    for (int j = 1; j < 6; j++)
        if (fabs(wheels[j]) > mx) mx = fabs(wheels[j]);
    if (mx > lim) { /* motor saturation; anti-windup: hold the integrals */
        for (int j = 0; j < 6; j++) wheels[j] = fmin(lim, fmax(-lim, wheels[j]));
        na1 = a1; na2 = a2; nb1 = b1; nb2 = b2;
        sat = 1.0;
    }
    if (g.bad) return RC_NUMERIC;
    /* ---- the records, at the layouts' offsets ---- */
    double *R = rec;
#define PUT(F, ...) do { const double v_[] = {__VA_ARGS__}; \
        memcpy(R + off[F_##F], v_, sizeof v_); } while (0)
    PUT(Q, xb, yb, in[I_WA1], psi1, psi2, in[I_WA0], dp);
    PUT(ETA, e0, e1);
    PUT(Y, y0, y1);
    PUT(Y_DOT, s.ydot_x, s.ydot_y);
    PUT(Y_D, yd0, yd1);
    PUT(YD_DOT, yvd0, yvd1);
    PUT(YD_DDOT, yad0, yad1);
    PUT(E, ee0, ee1);
    PUT(E_DOT, ed0, ed1);
    PUT(V_EQ, ve0, ve1);
    PUT(V_S, vs0, vs1);
    PUT(V, v0, v1);
    PUT(U, u0, u1);
    PUT(W, s.w_x, s.w_y);
    PUT(MU, mu0, mu1);
    PUT(U_F, uf0, uf1);
    memcpy(R + off[F_TAU_WHEELS], wheels, sizeof wheels);
    memcpy(R + off[F_TAU_STEER], steer, sizeof steer);
    memcpy(R + off[F_TAU_PAR], tp, sizeof tp);
    for (int i = 0; i < 7; i++) R[off[F_TAU_NULL] + i] = t7[i] - tp[i]; /* W τa */
    memcpy(R + off[F_TAU], t7, sizeof t7);
    memcpy(R + off[F_T_TAU7], t7, sizeof t7);
    memcpy(R + off[F_T_TAU_PAR7], tp, sizeof tp);
    memcpy(R + off[F_T_TAU_NULL], tn, sizeof tn);
    memcpy(R + off[F_T_TAU_A], ta, sizeof ta);
    for (int j = 0; j < 6; j++) R[off[F_T_TAU_WHEELS] + j] = t7[T7[j]];
    memcpy(R + off[F_T_LAMBDA_HAT], lam, sizeof lam);
    double lF = lam[0], lC = lam[1];
    PUT(T_LAMBDA_WHEELS, lam[2], 0.5 * lF, lam[3], 0.5 * lF, lam[4], 0.5 * lC, lam[5], 0.5 * lC, lam[6], 0.0,
        lam[7], 0.0); /* Assumption 5.8 */
    PUT(T_N_HAT, n[4], n[5], n[0], n[1], n[2], n[3]);
    memcpy(R + off[F_T_N_HAT_THESIS], n, sizeof n);
    memcpy(R + off[F_T_H], fp.h, sizeof fp.h);
    PUT(T_D_HAT, dh0, dh1);
    memcpy(R + off[F_T_RATIOS], ratios, sizeof ratios);
    double rF = ratios[0], rC = ratios[1];
    PUT(T_RATIOS_WHEELS, ratios[2], rF, ratios[3], rF, ratios[4], rC, ratios[5], rC, ratios[6], 0.0, ratios[7], 0.0);
#undef PUT
    double A[N_A] = {na1, na2, nb1, nb2, sat, nz0, nz1, nf0, nf1, varpi, guard, peak,
                     gb ? gb[0] : 0.0, gb ? gb[1] : 0.0, gb ? gb[2] : -k[K_GU], dh0, dh1,
                     al.mode, al.fallback, al.ranks, al.rank, al.iterations, al.cost, al.nkilled};
    for (int i = 0; i < al.nkilled; i++) A[A_KILLED0 + i] = al.killed[i];
    /* every number the step hands out is finite, as the reference's (else the reference decides) */
    for (int i = 0; i < off[N_F]; i++)
        if (!isfinite(rec[i])) return RC_NUMERIC;
    for (int i = 0; i < A_MODE; i++)
        if (!isfinite(A[i])) return RC_NUMERIC;
    if (sensor) {
        for (int i = 0; i < N_SA; i++) /* the σ are NaN only where the model's estimate stands */
            if (!isfinite(sout[i]) && !(i >= SA_SN0 && isnan(sout[i]))) return RC_NUMERIC;
        memcpy(so, sout, sizeof sout);
    }
    memcpy(aux, A, sizeof A);
    return RC_OK;
}

/* ---- the desired trajectory's block integration (rovertrac/trajectory.py) -------------------
 *
 * A transcription of _Profile.checked / eta_at, _rk4, _build_block, _quintic, _record and the
 * profile checks of _checked_grid, with rovertrac/model: theta_of, drive_column (q1_velocity),
 * look_ahead, decoupling_matrix, decoupling_matrix_dot, drift_w, in the same order of operations.
 * numpy's 2x2 matrix-vector product (F @ η) rounds as its BLAS does; MATMUL_FMA says how: 1 for
 * fma(F00, e0, F01 e1) per row (this machine's OpenBLAS), 0 for F00 e0 + F01 e1; rovertrac.trajectory
 * probes numpy and passes the one that reproduces it (or runs the Python reference). Anything the
 * reference would raise on (a failed profile check, a division by zero, sin or cos of a non-finite
 * number) or a non-finite result returns nonzero: the reference then runs and decides.
 *
 * prof: RW L C LA DELTA0 NSP NST MATMUL_FMA, then NSP speed segments of 6 (kind: 0 const_accel,
 * 1 hold, 2 sin_growing, 3 sin2_speed; t0 v0 a g w), then NST steering trapezoids of 9 (t0 tr th
 * tf r and the four corners). */

enum { TP_RW, TP_L, TP_C, TP_LA, TP_DELTA0, TP_NSP, TP_NST, TP_FMA, TP_N };

static const double TRAJ_PI = 3.141592653589793; /* math.pi, the same double (M_PI is not C99) */

typedef struct {
    double Rw, L, c, l, r, k, rw2c, d0;
    int nsp, nst, fma;
    const double *sp, *st;
    int bad;
} tprof_t;

static void tprof(const double *prof, tprof_t *P) {
    P->Rw = prof[TP_RW];
    P->L = prof[TP_L];
    P->c = prof[TP_C];
    P->l = prof[TP_LA];
    P->r = P->Rw / P->L;              /* Rw/L */
    P->k = 2.0 * P->c / P->L;         /* 2c/L */
    P->rw2c = P->Rw / (2.0 * P->c);   /* Rw/(2c) (3.41) */
    P->d0 = prof[TP_DELTA0];
    P->nsp = (int)prof[TP_NSP];
    P->nst = (int)prof[TP_NST];
    P->fma = prof[TP_FMA] != 0.0;
    P->sp = prof + TP_N;
    P->st = prof + TP_N + 6 * P->nsp;
    P->bad = 0;
}

/* math.sin / math.cos raise on an infinite argument; division by zero raises */
static inline double tsin(tprof_t *P, double x) { if (!isfinite(x)) P->bad = 1; return sin(x); }
static inline double tcos(tprof_t *P, double x) { if (!isfinite(x)) P->bad = 1; return cos(x); }
static inline double tdiv(tprof_t *P, double a, double b) { if (b == 0.0) { P->bad = 1; return 0.0; } return a / b; }

/* numpy's (2x2) @ (2,) as this process's numpy rounds it (MATMUL_FMA) */
static inline void matvec2(int f, const double *F, double e0, double e1, double *o) {
    if (f) {
        o[0] = fma(F[0], e0, F[1] * e1);
        o[1] = fma(F[2], e0, F[3] * e1);
    } else {
        o[0] = F[0] * e0 + F[1] * e1;
        o[1] = F[2] * e0 + F[3] * e1;
    }
}

void rc_matvec2(int f, const double *F, const double *e, double *o) { matvec2(f, F, e[0], e[1], o); }

/* _Profile.checked: (v, a, δp, δ̇p, δ̈p, av, ∂av/∂δp) at t with the segments active at mid;
 * returns 0 where the reference raises a TrajectoryError (backward speed, steering out of range) */
static int tchecked(tprof_t *P, double t, double mid, double *o) {
    /* speed: the segment of bisect_right(starts, mid) - 1 (index -1: the last, as Python's) */
    int i = -1;
    for (int j = 0; j < P->nsp; j++)
        if (P->sp[6 * j + 1] <= mid) i = j; else break;
    if (i < 0) i = P->nsp - 1;
    const double *s = P->sp + 6 * i;
    int kind = (int)s[0];
    double t0 = s[1], v0 = s[2], sa = s[3], g = s[4], w = s[5];
    double tau = t - t0, v, a;
    if (kind == 0) { /* const_accel */
        v = v0 + sa * tau;
        a = sa;
    } else if (kind == 1) { /* hold */
        v = v0;
        a = 0.0;
    } else if (kind == 2) { /* sin_growing: ∫ g τ sin(wτ) dτ */
        double sn = tsin(P, w * tau), cs = tcos(P, w * tau);
        v = v0 + tdiv(P, g * (sn - w * tau * cs), w * w);
        a = g * tau * sn;
    } else { /* sin2_speed */
        double sn = tsin(P, w * tau), cs = tcos(P, w * tau);
        v = v0 + g * tau * sn * sn;
        a = g * (sn * sn + 2.0 * w * tau * sn * cs);
    }
    /* steering: the trapezoids' pieces at mid, evaluated at t */
    double d = P->d0, dd = 0.0, ddd = 0.0;
    for (int j = 0; j < P->nst; j++) {
        const double *q = P->st + 9 * j;
        double s0 = q[0], tr = q[1], th = q[2], tf = q[3], r = q[4];
        int piece = mid < q[5] ? 0 : mid < q[6] ? 1 : mid < q[7] ? 2 : mid < q[8] ? 3 : 4;
        double pa, pb, pc;
        if (piece == 0) {
            pa = 0.0; pb = 0.0; pc = 0.0;
        } else if (piece == 1) {
            double u = t - s0;
            pa = tdiv(P, 0.5 * r * u * u, tr); pb = tdiv(P, r * u, tr); pc = tdiv(P, r, tr);
        } else if (piece == 2) {
            double u = t - s0 - tr;
            pa = 0.5 * r * tr + r * u; pb = r; pc = 0.0;
        } else if (piece == 3) {
            double u = t - s0 - tr - th;
            pa = 0.5 * r * tr + r * th + r * u - tdiv(P, 0.5 * r * u * u, tf);
            pb = r - tdiv(P, r * u, tf);
            pc = tdiv(P, -r, tf);
        } else {
            pa = r * (th + 0.5 * (tr + tf)); pb = 0.0; pc = 0.0;
        }
        d += pa;
        dd += pb;
        ddd += pc;
    }
    if (v < -1e-9) return 0;
    double sd = tsin(P, d), cd = tcos(P, d);
    double av = P->r * (P->L * cd + P->c * sd), dav = P->r * (-P->L * sd + P->c * cd); /* drive_speed (3.36) */
    if (fabs(d) >= 0.5 * TRAJ_PI || av <= 1e-3 * P->Rw) return 0;
    o[0] = v; o[1] = a; o[2] = d; o[3] = dd; o[4] = ddd; o[5] = av; o[6] = dav;
    return 1;
}

/* _Profile.eta_at: η, η̇ at t (segments at mid) and the speed; 0 where checked fails */
static int teta(tprof_t *P, double t, double mid, double *eta, double *etad, double *v) {
    double o[7];
    if (!tchecked(P, t, mid, o)) return 0;
    double dav = o[6] * o[3]; /* d(av)/dt */
    eta[0] = tdiv(P, o[0], o[5]);
    eta[1] = o[3];
    etad[0] = tdiv(P, o[1] * o[5] - o[0] * dav, o[5] * o[5]);
    etad[1] = o[4];
    if (v) *v = o[0];
    return 1;
}

static inline double tmid_right(const double *tn, int n, int k) {
    double t = tn[k];
    return k < n - 1 ? 0.5 * (t + tn[k + 1]) : 0.5 * (tn[k - 1] + t);
}

/* q1_velocity: q̇ = N(q) η (3.45) through drive_column and fr_spin_ratio_at */
static void tq1v(tprof_t *P, const double *x, const double *e, double *o) {
    double th = P->rw2c * (x[4] - x[3]); /* θ (3.41) */
    double dp = x[6];
    double sp = tsin(P, dp), cp = tcos(P, dp), st = tsin(P, th), ct = tcos(P, th);
    double a = P->r * (P->L * cp + P->c * sp); /* drive_speed (3.36) */
    double k = P->k;
    double ds = atan2(sp, cp + k * sp); /* ackermann_terms (3.34) */
    double D = 1.0 + k * (2.0 * sp * cp) + k * k * sp * sp;
    if (D == 0.0 || D * D == 0.0) P->bad = 1;
    double ss = tsin(P, ds), cs = tcos(P, ds);
    double n41 = sp * (k * cs + ss) + cp * cs; /* N̂4,1 (3.36) */
    double e0 = e[0], e1 = e[1];
    o[0] = a * ct * e0;
    o[1] = a * st * e0;
    o[2] = n41 * e0;
    o[3] = cp * e0;
    o[4] = (k * sp + cp) * e0; /* 2c/L sin δp + cos δp, as drive_column (k = 2c/L, the same double) */
    o[5] = e0;
    o[6] = e1;
}

/* _rk4: q at node k+1 from q at node k (η(t_k) = eta_r); left: η̇ at t_k+1 from the left */
static int trk4(tprof_t *P, const double *tn, int k, const double *q, const double *eta_r, double *qo,
                double *left) {
    double t = tn[k], t1 = tn[k + 1];
    double h = t1 - t, tm = t + 0.5 * h;
    double em[2], emd[2], e1[2];
    if (!teta(P, tm, tm, em, emd, 0) || !teta(P, t1, tm, e1, left, 0)) return 0;
    double k1[7], k2[7], k3[7], k4[7], x[7];
    tq1v(P, q, eta_r, k1);
    for (int i = 0; i < 7; i++) x[i] = q[i] + 0.5 * h * k1[i];
    tq1v(P, x, em, k2);
    for (int i = 0; i < 7; i++) x[i] = q[i] + 0.5 * h * k2[i];
    tq1v(P, x, em, k3);
    for (int i = 0; i < 7; i++) x[i] = q[i] + h * k3[i];
    tq1v(P, x, e1, k4);
    for (int i = 0; i < 7; i++) qo[i] = q[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    return 1;
}

/* decoupling_matrix F (3.47) and drift_w w = Ḟ η (3.20) at q */
static void tF(tprof_t *P, const double *q, const double *eta, double *F, double *w) {
    double L = P->L, l = P->l, r = P->r;
    double th = P->rw2c * (q[4] - q[3]), dp = q[6];
    double a = th + dp, s = tsin(P, dp), sa = tsin(P, a), ca = tcos(P, a); /* one sin, cos each: the same values */
    F[0] = r * (L * ca - l * sa * s); /* (3.47) */
    F[1] = -l * sa;
    F[2] = r * (L * sa + l * ca * s);
    F[3] = l * ca;
    double cd = tcos(P, dp), e0 = eta[0], dpd = eta[1];
    double ad = r * s * e0 + dpd; /* θ̇ + δ̇p */
    double Fd[4];
    Fd[0] = r * (-L * sa * ad - l * (ca * ad * s + sa * cd * dpd));
    Fd[1] = -l * ca * ad;
    Fd[2] = r * (L * ca * ad + l * (-sa * ad * s + ca * cd * dpd));
    Fd[3] = -l * sa * ad;
    matvec2(P->fma, Fd, e0, dpd, w); /* (3.20) */
}

/* look_ahead y(q) (3.46) */
static void tlook(tprof_t *P, const double *q, double *y) {
    double L = P->L, c = P->c, l = P->l;
    double th = P->rw2c * (q[4] - q[3]), dp = q[6];
    double st = tsin(P, th), ct = tcos(P, th), sa = tsin(P, dp + th), ca = tcos(P, dp + th);
    y[0] = q[0] + L * ct - c * st + l * ca; /* (3.46) */
    y[1] = q[1] + L * st + c * ct + l * sa;
}

/* _quintic: c0..c5 in s = (t - t0)/h of the quintic Hermite */
static void tquintic(double h, double p0, double v0, double a0, double p1, double v1, double a1, double *c) {
    v0 = v0 * h; v1 = v1 * h; a0 = a0 * h * h; a1 = a1 * h * h;
    double c0 = p0, c1 = v0, c2 = 0.5 * a0;
    double d = p1 - c0 - c1 - c2, e = v1 - c1 - 2.0 * c2, f = a1 - 2.0 * c2;
    c[0] = c0; c[1] = c1; c[2] = c2;
    c[3] = 10.0 * d - 4.0 * e + 0.5 * f;
    c[4] = -15.0 * d + 7.0 * e - f;
    c[5] = 6.0 * d - 3.0 * e + 0.5 * f;
}

/* _record: t0, 1/h, the position, velocity and acceleration coefficients (32 numbers) */
static void trecord(tprof_t *P, double t0, double h, const double *cx, const double *cy, double *o) {
    double ih = tdiv(P, 1.0, h);
    int n = 0;
    o[n++] = t0;
    o[n++] = ih;
    for (int j = 0; j < 6; j++) o[n++] = cx[j];
    for (int j = 0; j < 6; j++) o[n++] = cy[j];
    for (int m = 0; m < 2; m++) {
        const double *c = m ? cy : cx;
        for (int j = 1; j < 6; j++) o[n++] = (double)j * c[j] * ih;
    }
    for (int m = 0; m < 2; m++) {
        const double *c = m ? cy : cx;
        for (int j = 2; j < 6; j++) o[n++] = (double)(j * (j - 1)) * c[j] * ih * ih;
    }
}

#define TRAJ_RECORD 32

/* _build_block: nodes k0..k1 of the grid tn (n nodes) from q (7) at node k0, left (2) the η̇ there
 * from the left (has_left 0: none, t = 0). Writes Q (m x 7), ETA (m x 2), V (m), Y, YD, YDD (m x 2,
 * YDD the right limits), coef ((m - 1) x 32) with m = k1 - k0 + 1, and q, left at node k1 (left
 * unchanged for m = 1). Returns 0, or 1 for the reference to decide. */
int rc_traj_block(const double *prof, const double *tn, int n, int k0, int k1, double *q, double *left, int has_left,
                  double *Q, double *ETA, double *V, double *Y, double *YD, double *YDD, double *coef) {
    tprof_t P;
    tprof(prof, &P);
    int m = k1 - k0 + 1;
    if (k0 < 0 || k1 >= n || m < 1) return 1;
    double cq[7], lf[2], F[4], w[2], etad[2], ydl[4]; /* ydl: YDD left limits of the current and next node */
    memcpy(cq, q, sizeof cq);
    lf[0] = left[0];
    lf[1] = left[1];
    int hl = has_left != 0;
    double prev_y[2] = {0}, prev_yd[2] = {0}, prev_ydd[2] = {0};
    for (int i = 0; i < m; i++) {
        int k = k0 + i;
        double *eta = ETA + 2 * i;
        if (!teta(&P, tn[k], tmid_right(tn, n, k), eta, etad, V + i)) return 1;
        memcpy(Q + 7 * i, cq, sizeof cq);
        tF(&P, cq, eta, F, w);
        double *y = Y + 2 * i, *yd = YD + 2 * i, *ydd = YDD + 2 * i, fe[2];
        tlook(&P, cq, y);
        matvec2(P.fma, F, eta[0], eta[1], yd); /* (3.21) */
        matvec2(P.fma, F, etad[0], etad[1], fe);
        ydd[0] = fe[0] + w[0]; /* (3.22) */
        ydd[1] = fe[1] + w[1];
        if (hl) {
            matvec2(P.fma, F, lf[0], lf[1], fe); /* (3.22), left limit */
            ydl[0] = fe[0] + w[0];
            ydl[1] = fe[1] + w[1];
        } else {
            ydl[0] = ydd[0];
            ydl[1] = ydd[1];
        }
        if (i > 0) { /* the interval i-1 .. i */
            double h = tn[k] - tn[k - 1], cx[6], cy[6];
            tquintic(h, prev_y[0], prev_yd[0], prev_ydd[0], y[0], yd[0], ydl[0], cx);
            tquintic(h, prev_y[1], prev_yd[1], prev_ydd[1], y[1], yd[1], ydl[1], cy);
            trecord(&P, tn[k - 1], h, cx, cy, coef + TRAJ_RECORD * (i - 1));
        }
        prev_y[0] = y[0]; prev_y[1] = y[1];
        prev_yd[0] = yd[0]; prev_yd[1] = yd[1];
        prev_ydd[0] = ydd[0]; prev_ydd[1] = ydd[1];
        if (i == m - 1) break;
        double nq[7];
        if (!trk4(&P, tn, k, cq, eta, nq, lf)) return 1;
        memcpy(cq, nq, sizeof cq);
        hl = 1;
        if (P.bad) return 1;
    }
    if (P.bad) return 1;
    for (int i = 0; i < 7 * m; i++)
        if (!isfinite(Q[i])) return 1;
    for (int i = 0; i < 2 * m; i++)
        if (!isfinite(ETA[i]) || !isfinite(Y[i]) || !isfinite(YD[i]) || !isfinite(YDD[i])) return 1;
    for (int i = 0; i < TRAJ_RECORD * (m - 1); i++)
        if (!isfinite(coef[i])) return 1;
    memcpy(q, cq, sizeof cq);
    if (m > 1) {
        left[0] = lf[0];
        left[1] = lf[1];
    }
    return 0;
}

/* _checked_grid's profile checks: node k's right limit, then the RK4 midpoint and end of interval k,
 * for every node of tn (n nodes). Returns 0 when every check passes with finite numbers, else 1
 * (the reference then runs the checks and raises the same error). */
int rc_traj_check(const double *prof, const double *tn, int n) {
    tprof_t P;
    tprof(prof, &P);
    double o[7];
    for (int k = 0; k < n; k++) {
        double t = tn[k];
        if (!tchecked(&P, t, tmid_right(tn, n, k), o)) return 1;
        if (k < n - 1) {
            double t1 = tn[k + 1], tm = t + 0.5 * (t1 - t);
            if (!tchecked(&P, tm, tm, o) || !tchecked(&P, t1, tm, o)) return 1;
        }
        if (P.bad) return 1;
    }
    return P.bad;
}
