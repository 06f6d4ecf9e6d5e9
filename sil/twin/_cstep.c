/* Wheel-frame friction override and stepping loop of the rovertrac twin, in C.
 *
 * Same computation as sil/twin/override.py (the reference, kept for tests): after
 * mj_step1, every wheel contact gets the frame (n, t_long, t_lat) or, for the box, a single
 * friction direction along a box diagonal; then the constraint rows are rebuilt and
 * mj_step2 runs. Compiled at first use by sil/twin/cstep.py against the MuJoCo headers and
 * library shipped in the mujoco wheel.
 */
#include <math.h>
#include <mujoco/mujoco.h>

typedef struct {
  const int* geom_wheel;    /* (ngeom) wheel index or -1 */
  const double* geom_sign;  /* (ngeom) +1 A geoms, -1 B geoms */
  const int* wheel_body;    /* (nw) */
  const double* mu_long;    /* (nw) */
  const double* mu_lat;     /* (nw) */
  const double* patches;    /* (npatch, 6) x0 x1 y0 y1 mu_long mu_lat */
  double* wheel_normal;     /* (nw, 3) out: mean normal toward the wheel (if track_normals) */
  double mu_tiny;
  int nw, box, npatch, track_normals;
  int edit;   /* 0: leave contacts alone (for the bitwise test against mj_step) */
  int fused;  /* 1: edit inside step1 (one constraint build); 0: edit after step1 and rebuild */
  int centre; /* bit w set: move wheel w's contacts along the axle onto its mid-plane */
  int tread;  /* bit w set: replace wheel w's contacts by tread slices (override.py, tread_slices) */
  int kmax;   /* row length of offsets */
  const int* nslice;     /* (nw) slices of each wheel, <= 16 */
  const double* offsets; /* (nw, kmax) axle offsets s_j [m] */
  double radius;         /* wheel radius [m] */
  double margin;         /* TREAD_MARGIN [m] */
  double soften;         /* TREAD_SOFTENING: a slice's solref is (tc sqrt(K/2 max(K/2,1)) soften, dampratio / sqrt(max(K/2,1))) */
  struct rt_soil* soil;  /* the soil under the wheels (rt_soil_t, below), or NULL: rigid ground */
} rt_override_t;

static void cross(const double* a, const double* b, double* c) {
  c[0] = a[1] * b[2] - a[2] * b[1];
  c[1] = a[2] * b[0] - a[0] * b[2];
  c[2] = a[0] * b[1] - a[1] * b[0];
}

/* ---- soil under the wheels: the C path of sil/twin/soil.py (SoilContact) -------------------
 * The Wong–Reece law of rovertrac/terramechanics.py (wheel_forces: the same Gauss–Legendre
 * nodes and weights, passed in from numpy; sums in numpy's pairwise order), the rut grid of
 * SoilGrid (bilinear read, press) and the wrench and truth of SoilContact.compute/apply.
 * Sources of the equations: as in rovertrac/terramechanics.py ([WR] Wong & Reece 1967,
 * [W] Wong, Theory of Ground Vehicles, [I] Ishigami et al. 2007, [SCM] Chrono's SCMTerrain). */

#define RT_SOIL_NP 14  /* doubles per soil (cstep.soil_row): see rt_soil_t.soils */
#define RT_SOIL_QMAX 64

typedef struct rt_soil {
  int nw;
  const int* wheel_body;     /* (nw) */
  const int* geom_wheel;     /* (ngeom) wheel index or -1 */
  int root;                  /* body whose subtree CoM cvel is about */
  double r, b, g;            /* wheel radius, width [m], gravity [m/s^2] */
  int nsoil;
  const double* soils;       /* (nsoil, RT_SOIL_NP): n, kc/b + kphi, c, tan phi, K, K_lat, c1, c2, K_e, R,
                                D1, D2, rho, unused */
  int base;                  /* soil index of the ground outside the patches, -1 rigid */
  int npatch;
  const double* patches;     /* (npatch, 5): x_min x_max y_min y_max soil index (-1 rigid); later ones win */
  int nq;                    /* Gauss–Legendre nodes per piece (terramechanics.N_NODES) */
  const double* gl_u;        /* (nq) nodes on [0, 1] */
  const double* gl_w;        /* (nq) weights on [0, 1] */
  float* zp;                 /* (ny, nx) rut grid: plastic sinkage [m] */
  int nx, ny;
  double x0, y0, cell;
  double* pressed;           /* (nw, 3) x, y, z of each wheel's last press */
  int memory;                /* press ruts and reload in them (0 while set down / in a readout) */
  int add;                   /* add the wrench to xfrc_applied (external forces set there) */
  double v_eps, v_dir, beta0, press_behind, press_dz;  /* terramechanics.V_EPS, V_DIR, BETA0; soil.PRESS_* */
  unsigned char* on_soil;    /* (nw) out */
  double* force;             /* (nw, 3) out: [long, lat, normal] soil force in wheel axes */
  double* slip_vel;          /* (nw, 2) out: contact-point velocity [long, lat] */
  double* axes;              /* (nw, 3, 3) out: rows long, lat, normal */
  double* cols;              /* (nw, 5) out: sinkage, rut depth, slip, torque, motion resistance */
  double* wrench;            /* (nw, 6) out: world force, torque */
} rt_soil_t;

/* numpy's pairwise sum of n <= 128 doubles (8 accumulators), so the quadrature sums round as np.sum */
static double np_sum(const double* a, int n) {
  if (n < 8) {
    double s = 0.0;
    for (int i = 0; i < n; i++) s += a[i];
    return s;
  }
  double r[8];
  for (int j = 0; j < 8; j++) r[j] = a[j];
  int i = 8;
  for (; i < n - (n % 8); i += 8)
    for (int j = 0; j < 8; j++) r[j] += a[i + j];
  double s = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
  for (; i < n; i++) s += a[i];
  return s;
}

static double clipd(double x, double lo, double hi) { return x < lo ? lo : (x > hi ? hi : x); }
static double signd(double x) { return x > 0 ? 1.0 : (x < 0 ? -1.0 : 0.0); }

/* (s, kappa): terramechanics.slip_ratio */
static void soil_slip(const rt_soil_t* S, double vx, double ro, double* s, double* kap) {
  double sgn = ro + vx >= 0.0 ? 1.0 : -1.0;
  double den = fmax(fmax(fabs(ro), fabs(vx)), S->v_eps);
  *s = clipd(sgn * (ro - vx) / den, -1.0, 1.0);
  *kap = tanh((ro + vx) / (2.0 * S->v_dir));
}

/* Node angles of terramechanics.node_angles: th (2nq), star (2nq), weights (2nq). */
static void soil_nodes(const rt_soil_t* S, double t1, double tm, double* th, double* star, double* wq) {
  int q = S->nq;
  for (int i = 0; i < q; i++) {
    double u = S->gl_u[i];
    th[i] = tm * u;                      /* [0, θm] */
    th[q + i] = tm + (t1 - tm) * u;      /* [θm, θ1] */
    star[i] = t1 - u * (t1 - tm);        /* θ* = θ1 − θ/θm (θ1 − θm) on [0, θm) ([WR]) */
    star[q + i] = th[q + i];
    wq[i] = tm * S->gl_w[i];
    wq[q + i] = (t1 - tm) * S->gl_w[i];
  }
}

/* σ_B(d) = (kc/b + kφ) dⁿ ([W] (2.11)); dⁿ with n = 1 is d itself (what pow returns, without its cost) */
static double soil_bekker(const double* P, double d) {
  double x = d > 0.0 ? d : 0.0;
  return P[1] * (P[0] == 1.0 ? x : pow(x, P[0]));
}

/* The stress geometry of one wheel at sinkage z and slip s: θ1, θm, the nodes θ, their cos and sin,
   cos θ*, the weights (terramechanics.wheel_forces, node_angles). */
typedef struct {
  double t1, tm, ct1, st1;
  double th[2 * RT_SOIL_QMAX], wq[2 * RT_SOIL_QMAX], cth[2 * RT_SOIL_QMAX], sth[2 * RT_SOIL_QMAX], cstar[2 * RT_SOIL_QMAX];
} soil_geom_t;

static void soil_geom(const rt_soil_t* S, const double* P, double z, double s, soil_geom_t* G) {
  double r = S->r, star[2 * RT_SOIL_QMAX];
  int q = S->nq;
  z = z > 0.0 ? z : 0.0;
  G->t1 = acos(clipd(1.0 - z / r, 0.0, 1.0));  /* θ1 = arccos(1 − z/r) ([WR]) */
  G->tm = clipd(P[6] + P[7] * s, 0.0, 1.0) * G->t1;  /* θm = (c1 + c2 s) θ1 ([I] eq. 5) */
  soil_nodes(S, G->t1, G->tm, G->th, star, G->wq);
  G->ct1 = cos(G->t1);
  G->st1 = sin(G->t1);
  for (int i = 0; i < 2 * q; i++) {
    G->cth[i] = cos(G->th[i]);
    G->sth[i] = sin(G->th[i]);
    G->cstar[i] = i < q ? cos(star[i]) : G->cth[i];  /* θ* = θ on [θm, θ1] */
  }
}

/* Wong–Reece forces of one wheel (terramechanics.wheel_forces with tan_beta, zp per node or NULL)
   on its geometry G: out = W, DP, T, Fy, theta1, theta_m, Rc. */
static void soil_law(const rt_soil_t* S, const double* P, const soil_geom_t* G, double s, double tb, const double* zp,
                     double* out) {
  double r = S->r, b = S->b;
  int q2 = 2 * S->nq;
  double aW[2 * RT_SOIL_QMAX], aR[2 * RT_SOIL_QMAX], aD[2 * RT_SOIL_QMAX], aT[2 * RT_SOIL_QMAX];
  double aU[2 * RT_SOIL_QMAX], aS[2 * RT_SOIL_QMAX];
  const double *th = G->th, *wq = G->wq;
  double t1 = G->t1, tm = G->tm, ct1 = G->ct1, st1 = G->st1, atb = fabs(tb);
  for (int i = 0; i < q2; i++) {
    double d = r * (G->cstar[i] - ct1);  /* depth at θ*: r (cos θ* − cos θ1) ([WR]) */
    double sigma = soil_bekker(P, d);     /* σ = (kc/b + kφ) rⁿ (cos θ* − cos θ1)ⁿ ([WR]; [W] (2.11)) */
    double c_ = G->cth[i], s_ = G->sth[i];
    if (zp && zp[i] > 0.0) {  /* SCM elastic–plastic step in a rut: min(K_e (d − z_p), σ_B(d)) at the rim's depth */
      double d_rim = r * (c_ - ct1);
      double el = P[8] * fmax(d_rim - zp[i], 0.0), bk = soil_bekker(P, d_rim);
      sigma = bk < el ? bk : el;
    }
    /* j(θ) = r [(θ1 − θ) − (1 − s)(sin θ1 − sin θ)] ([WR]; [W] (2.65)) */
    double j = r * ((t1 - th[i]) - (1.0 - s) * (st1 - s_));
    double tau_max = P[2] + sigma * P[3];
    double tau = signd(j) * tau_max * (1.0 - exp(-fabs(j) / P[4]));  /* Janosi–Hanamoto ([W] (2.56)) */
    aW[i] = wq[i] * (sigma * c_ + tau * s_);
    aR[i] = wq[i] * sigma * s_;
    aD[i] = wq[i] * tau * c_;
    aT[i] = wq[i] * tau;
    /* lateral: j_y = r (1 − s)(θ1 − θ)|tan β| ([I] eq. 9), τ_y ([I] eq. 10), F_u = r b ∫τ_y dθ ([I] eq. 11) */
    double jy = r * (1.0 - s) * (t1 - th[i]) * atb;
    aU[i] = atb > 0.0 ? wq[i] * tau_max * (1.0 - exp(-jy / P[5])) : 0.0;  /* j_y = 0: τ_y = 0 */
    /* side wall ([I] eqs. 12-14): R_b(h) = D1 (c h + D2 ρ g h²/2), h = r (cos θ − cos θ1) */
    double h = r * (c_ - ct1);
    double Rb = P[10] * (P[2] * h + 0.5 * P[11] * P[12] * S->g * h * h);
    aS[i] = wq[i] * Rb * (r - h * c_);
  }
  double W = r * b * np_sum(aW, q2);  /* W = r b ∫(σ cos θ + τ sin θ) dθ ([WR]) */
  double Rc = r * b * np_sum(aR, q2);
  double DP = r * b * np_sum(aD, q2) - Rc;  /* DP = r b ∫(τ cos θ − σ sin θ) dθ ([WR]) */
  double T = r * r * b * np_sum(aT, q2);  /* T = r² b ∫τ dθ ([WR]) */
  double Fu = r * b * np_sum(aU, q2), Fs = np_sum(aS, q2);
  double Fy = -signd(tb) * Fu - tanh(tb / S->beta0) * Fs;
  out[0] = W; out[1] = DP; out[2] = T; out[3] = Fy; out[4] = t1; out[5] = tm; out[6] = Rc;
}

/* The law for k states (tests: against terramechanics.wheel_forces): z, s, tan β (k), zp (k, 2nq)
   or NULL, out (k, 7). */
void rt_soil_law(const rt_soil_t* S, int isoil, int k, const double* z, const double* s, const double* tb,
                 const double* zp, double* out) {
  const double* P = S->soils + RT_SOIL_NP * isoil;
  soil_geom_t G;
  for (int i = 0; i < k; i++) {
    soil_geom(S, P, z[i], s[i], &G);
    soil_law(S, P, &G, s[i], tb[i], zp ? zp + 2 * S->nq * i : NULL, out + 7 * i);
  }
}

/* SoilGrid.sample: bilinear z_p at (x, y), cell centres carry the values, 0 outside. */
static double soil_sample(const rt_soil_t* S, double x, double y) {
  double fx = (x - S->x0) / S->cell - 0.5, fy = (y - S->y0) / S->cell - 0.5;
  int nx = S->nx, ny = S->ny;
  if (!(fx >= 0 && fx <= nx - 1 && fy >= 0 && fy <= ny - 1)) return 0.0;
  fx = clipd(fx, 0, nx - 1.000001);
  fy = clipd(fy, 0, ny - 1.000001);
  int i = (int)fx, j = (int)fy;
  double a = fx - i, b = fy - j;
  const float* z = S->zp;
  double z00 = z[(long)j * nx + i], z01 = z[(long)j * nx + i + 1], z10 = z[(long)(j + 1) * nx + i],
         z11 = z[(long)(j + 1) * nx + i + 1];
  return (1 - a) * (1 - b) * z00 + a * (1 - b) * z01 + (1 - a) * b * z10 + a * b * z11;
}

/* SoilGrid.press of one wheel: bottom point (bx, by), direction of motion (lx, ly), sinkage z,
   half length x1 = r sin θ1. Keeps max(z_p, d − σ_B(d)/K_e) ([SCM] plastic branch) behind it. */
static void soil_press(rt_soil_t* S, const double* P, double bx, double by, double lx, double ly, double z,
                       double x1) {
  double c = S->cell, r = S->r, b = S->b;
  if (z <= 0.0) return;
  /* the cells that can be pressed: the box around the rectangle u in [-x1, 0], |v| <= b/2 behind the
     bottom point, one cell wider (SoilGrid.press scans a square twice as large; the rest is never pressed) */
  double ex = fabs(ly) * 0.5 * b, ey = fabs(lx) * 0.5 * b;  /* half extents of the rear edge along x, y */
  double xa = fmin(bx, bx - x1 * lx) - ex - c, xb = fmax(bx, bx - x1 * lx) + ex + c;
  double ya = fmin(by, by - x1 * ly) - ey - c, yb = fmax(by, by - x1 * ly) + ey + c;
  if (xb < S->x0 || yb < S->y0) return;
  int i0 = (int)((xa - S->x0) / c), i1 = (int)((xb - S->x0) / c) + 1;
  int j0 = (int)((ya - S->y0) / c), j1 = (int)((yb - S->y0) / c) + 1;
  if (i0 < 0) i0 = 0;
  if (j0 < 0) j0 = 0;
  if (i1 > S->nx) i1 = S->nx;
  if (j1 > S->ny) j1 = S->ny;
  for (int j = j0; j < j1; j++) {
    double dy = S->y0 + (j + 0.5) * c - by;
    for (int i = i0; i < i1; i++) {
      double dx = S->x0 + (i + 0.5) * c - bx;
      double u = dx * lx + dy * ly, v = -dx * ly + dy * lx;
      if (!(u <= -S->press_behind * c && u > -x1 && fabs(v) <= 0.5 * b)) continue;
      double d = z - (r - sqrt(fmax(r * r - u * u, 0.0)));  /* depth of the rim below the surface */
      double zpl = fmax(d - soil_bekker(P, d) / P[8], 0.0);  /* terramechanics.plastic_depth */
      float f = (float)zpl, *cellp = S->zp + (long)j * S->nx + i;
      if (f > *cellp) *cellp = f;
    }
  }
}

/* SoilContact.soil_at: the soil index at (x, y), -1 rigid. */
static int soil_at(const rt_soil_t* S, double x, double y) {
  int k = S->base;
  for (int p = 0; p < S->npatch; p++) {
    const double* Q = S->patches + 5 * p;
    if (Q[0] <= x && x <= Q[1] && Q[2] <= y && y <= Q[3]) k = (int)Q[4];
  }
  return k;
}

/* Which wheels stand on soil (from the wheel centres of the last kinematics). */
static void soil_where(const mjData* d, rt_soil_t* S) {
  for (int w = 0; w < S->nw; w++) {
    const double* pc = d->xpos + 3 * S->wheel_body[w];
    S->on_soil[w] = soil_at(S, pc[0], pc[1]) >= 0;
  }
}

/* SoilContact.compute: the soil state and wrench of every wheel at the state of d (after the
   kinematics and velocities of step1), and the ruts pressed when memory is on. */
void rt_soil_compute(const mjData* d, rt_soil_t* S) {
  double r = S->r, b = S->b;
  const double* com = d->subtree_com + 3 * S->root;
  int q2 = 2 * S->nq, ndue = 0;
  double due[64][6];
  for (int w = 0; w < S->nw && w < 64; w++) {
    int body = S->wheel_body[w];
    const double* pc = d->xpos + 3 * body;
    const double* xm = d->xmat + 9 * body;
    double axle[3] = {xm[1], xm[4], xm[7]};
    double lon[3] = {axle[1], -axle[0], 0.0};  /* axle × ẑ */
    double ln = fmax(sqrt(lon[0] * lon[0] + lon[1] * lon[1] + lon[2] * lon[2]), 1e-12);
    lon[0] /= ln; lon[1] /= ln; lon[2] /= ln;
    double lat[3] = {-lon[1], lon[0], 0.0};  /* ẑ × long */
    double* ax = S->axes + 9 * w;
    for (int k = 0; k < 3; k++) { ax[k] = lon[k]; ax[3 + k] = lat[k]; ax[6 + k] = k == 2 ? 1.0 : 0.0; }
    const double* cv = d->cvel + 6 * body;
    double rr[3] = {pc[0] - com[0], pc[1] - com[1], pc[2] - com[2]}, wr[3];
    cross(cv, rr, wr);
    double v[3] = {cv[3] + wr[0], cv[4] + wr[1], cv[5] + wr[2]};
    double vx = v[0] * lon[0] + v[1] * lon[1] + v[2] * lon[2];
    double vy = v[0] * lat[0] + v[1] * lat[1] + v[2] * lat[2];
    double vn = v[2];
    double r_om = r * (cv[0] * axle[0] + cv[1] * axle[1] + cv[2] * axle[2]);
    double z = fmax(r - pc[2], 0.0);
    int ks = soil_at(S, pc[0], pc[1]);
    S->on_soil[w] = ks >= 0;
    double* F = S->force + 3 * w;
    double* C = S->cols + 5 * w;
    double* Wr = S->wrench + 6 * w;
    F[0] = F[1] = F[2] = 0.0;
    for (int k = 0; k < 5; k++) C[k] = 0.0;
    for (int k = 0; k < 6; k++) Wr[k] = 0.0;
    S->slip_vel[2 * w] = vx - r_om;
    S->slip_vel[2 * w + 1] = vy;
    if (ks < 0 || !(z > 0.0)) continue;
    const double* P = S->soils + RT_SOIL_NP * ks;
    double s, kap;
    soil_slip(S, vx, r_om, &s, &kap);
    double sgn = r_om + vx >= 0.0 ? 1.0 : -1.0;
    /* the rut is read ahead of the wheel centre's motion once it moves, else in the frame of the law */
    double ori = fabs(vx) > S->v_eps ? signd(vx) : sgn;
    double tanb = vy / fmax(fabs(vx), S->v_eps);
    soil_geom_t G;
    double zpn[2 * RT_SOIL_QMAX];
    soil_geom(S, P, z, s, &G);
    /* the rut under each node, at x = r sin θ ahead of the bottom point (read before this step presses) */
    for (int i = 0; i < q2; i++) {
      double ahead = ori * r * G.sth[i];
      zpn[i] = soil_sample(S, pc[0] + ahead * lon[0], pc[1] + ahead * lon[1]);
    }
    double reach = ori * (r * G.st1 + 1.5 * S->cell);  /* the rut met: just ahead of the entry point */
    double rut = soil_sample(S, pc[0] + reach * lon[0], pc[1] + reach * lon[1]);
    double f[7];
    soil_law(S, P, &G, s, tanb, S->memory ? zpn : NULL, f);
    /* SCM damping −R v_n over the contact's projected area b r sin θ1 */
    double N = fmax(f[0] - P[9] * vn * b * r * G.st1, 0.0);
    double Fl = kap * f[1];
    F[0] = Fl; F[1] = f[3]; F[2] = N;
    C[0] = z; C[1] = rut; C[2] = s * sgn; C[3] = kap * f[2]; C[4] = fabs(kap) * f[6];
    for (int k = 0; k < 3; k++) {
      Wr[k] = Fl * lon[k] + f[3] * lat[k] + (k == 2 ? N : 0.0);
      Wr[3 + k] = -(kap * f[2]) * axle[k];
    }
    if (S->memory) {  /* press where the wheel moved a quarter cell or sank PRESS_DZ since its last press */
      const double* pr = S->pressed + 3 * w;
      double moved = hypot(pc[0] - pr[0], pc[1] - pr[1]);
      if (moved >= 0.25 * S->cell || z >= pr[2] + S->press_dz) {
        double* q = due[ndue++];
        q[0] = w; q[1] = ks; q[2] = ori * lon[0]; q[3] = ori * lon[1]; q[4] = z; q[5] = r * G.st1;
      }
    }
  }
  /* every wheel read the grid as the step found it; now the due ones press (in wheel order) */
  for (int k = 0; k < ndue; k++) {
    const double* q = due[k];
    int w = (int)q[0];
    const double* pc = d->xpos + 3 * S->wheel_body[w];
    soil_press(S, S->soils + RT_SOIL_NP * (int)q[1], pc[0], pc[1], q[2], q[3], q[4], q[5]);
    double* pr = S->pressed + 3 * w;
    pr[0] = pc[0]; pr[1] = pc[1]; pr[2] = q[4];
  }
}

/* Exclude the rigid contacts of the wheels on soil; returns how many. */
static int soil_exclude(mjData* d, const rt_soil_t* S) {
  int n = 0, any = 0;
  for (int w = 0; w < S->nw; w++) any |= S->on_soil[w];
  if (!any) return 0;
  for (int i = 0; i < d->ncon; i++) {
    mjContact* c = d->contact + i;
    int w = S->geom_wheel[c->geom[1]] >= 0 ? S->geom_wheel[c->geom[1]] : S->geom_wheel[c->geom[0]];
    if (w >= 0 && S->on_soil[w]) { c->exclude = 1; n++; }
  }
  return n;
}

static void soil_xfrc(mjData* d, const rt_soil_t* S) {
  for (int w = 0; w < S->nw; w++) {
    double* x = d->xfrc_applied + 6 * S->wheel_body[w];
    for (int k = 0; k < 6; k++) x[k] = S->add ? x[k] + S->wrench[6 * w + k] : S->wrench[6 * w + k];
  }
}

/* SoilContact.apply: compute, put the wrench into xfrc_applied, exclude the rigid contacts. */
int rt_soil_apply(mjData* d, rt_soil_t* S) {
  rt_soil_compute(d, S);
  soil_xfrc(d, S);
  return soil_exclude(d, S);
}

/* Tread slices (override.py, ContactOverride._tread): for each tread wheel geom in increasing id,
   MuJoCo's contacts are excluded and up to nslice slices appended with mj_addContact. */
static void rt_tread(const mjModel* m, mjData* d, const rt_override_t* o) {
  int n0 = d->ncon;
  for (int g = 0; g < m->ngeom; g++) {
    int w = o->geom_wheel[g];
    if (w < 0 || !((o->tread >> w) & 1)) continue;
    double up[3] = {0, 0, 0};
    int i0 = -1;
    for (int i = 0; i < n0; i++) {
      const mjContact* c = d->contact + i;
      if (c->exclude) continue;
      int gg = o->geom_wheel[c->geom[1]] >= 0 ? c->geom[1] : c->geom[0];
      if (gg != g) continue;
      if (i0 < 0) i0 = i;
      for (int k = 0; k < 3; k++) up[k] += c->frame[k];
    }
    if (i0 < 0) continue;
    double sgn = o->geom_wheel[d->contact[i0].geom[1]] >= 0 ? 1.0 : -1.0;
    double l = sqrt(up[0] * up[0] + up[1] * up[1] + up[2] * up[2]);
    for (int k = 0; k < 3; k++) up[k] *= sgn / l;
    const double* xm = d->xmat + 9 * o->wheel_body[w];
    const double* cw = d->xpos + 3 * o->wheel_body[w];
    double a[3] = {xm[1], xm[4], xm[7]}, u[3];
    double ua = up[0] * a[0] + up[1] * a[1] + up[2] * a[2];
    for (int k = 0; k < 3; k++) u[k] = up[k] - ua * a[k];
    l = sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2]);
    for (int k = 0; k < 3; k++) u[k] /= l;
    double pts[16 * 3], depth[16];
    int ns = o->nslice[w] < 16 ? o->nslice[w] : 16;
    double sc = o->nslice[w] / 2.0;
    for (int j = 0; j < ns; j++) {
      for (int k = 0; k < 3; k++) pts[3 * j + k] = cw[k] + o->offsets[o->kmax * w + j] * a[k] - o->radius * u[k];
      depth[j] = INFINITY;
    }
    for (int i = 0; i < n0; i++) {
      mjContact* c = d->contact + i;
      if (c->exclude) continue;
      int gg = o->geom_wheel[c->geom[1]] >= 0 ? c->geom[1] : c->geom[0];
      if (gg != g) continue;
      double gp[3];
      for (int k = 0; k < 3; k++) gp[k] = c->pos[k] - 0.5 * c->dist * (sgn * c->frame[k]);
      for (int j = 0; j < ns; j++) {
        double dj = (pts[3 * j] - gp[0]) * up[0] + (pts[3 * j + 1] - gp[1]) * up[1] + (pts[3 * j + 2] - gp[2]) * up[2];
        if (dj < depth[j]) depth[j] = dj;
      }
    }
    mjContact nc = d->contact[i0];
    double sd = sc > 1.0 ? sc : 1.0; /* one slice row alone keeps MuJoCo's damping ratio */
    nc.solref[0] = d->contact[i0].solref[0] * sqrt(sc * sd) * o->soften;
    nc.solref[1] = d->contact[i0].solref[1] / sqrt(sd);
    nc.exclude = 0;
    nc.efc_address = -1;
    for (int i = 0; i < n0; i++) {
      mjContact* c = d->contact + i;
      if (c->exclude) continue;
      int gg = o->geom_wheel[c->geom[1]] >= 0 ? c->geom[1] : c->geom[0];
      if (gg == g) c->exclude = 1;
    }
    for (int j = 0; j < ns; j++) {
      if (!(depth[j] < o->margin)) continue;
      nc.dist = depth[j];
      for (int k = 0; k < 3; k++) nc.pos[k] = pts[3 * j + k] - 0.5 * depth[j] * up[k];
      if (mj_addContact(m, d, &nc)) break;
    }
  }
}

int rt_override(const mjModel* m, mjData* d, const rt_override_t* o) {
  int edited = 0;
  if (!o->edit) return 0;
  if (o->tread) rt_tread(m, d, o);
  double acc[64 * 3];
  int nw = o->nw < 64 ? o->nw : 64;
  if (o->track_normals) for (int i = 0; i < 3 * nw; i++) acc[i] = 0;
  for (int i = 0; i < d->ncon; i++) {
    mjContact* con = d->contact + i;
    int g = con->geom[1], on2 = 1;
    int w = o->geom_wheel[g];
    if (w < 0) { g = con->geom[0]; on2 = 0; w = o->geom_wheel[g]; }
    if (w < 0) continue;
    double* fr = con->frame;
    double n[3] = {fr[0], fr[1], fr[2]};
    const double* xm = d->xmat + 9 * o->wheel_body[w];
    double a[3] = {xm[1], xm[4], xm[7]}, tl[3], tt[3], t1[3], t2[3];
    cross(a, n, tl);
    double s = 1.0 / sqrt(tl[0] * tl[0] + tl[1] * tl[1] + tl[2] * tl[2]);
    tl[0] *= s; tl[1] *= s; tl[2] *= s;
    cross(n, tl, tt);
    double mul = o->mu_long[w], mut = o->mu_lat[w];
    for (int p = 0; p < o->npatch; p++) {
      const double* P = o->patches + 6 * p;
      if (con->pos[0] >= P[0] && con->pos[0] <= P[1] && con->pos[1] >= P[2] && con->pos[1] <= P[3]) {
        mul = P[4]; mut = P[5];
      }
    }
    con->friction[2] = con->friction[3] = con->friction[4] = 0;
    if (o->box) {
      double smut = o->geom_sign[g] * mut, hyp = sqrt(mul * mul + mut * mut);
      for (int k = 0; k < 3; k++) t1[k] = (mul * tl[k] + smut * tt[k]) / hyp;
      cross(n, t1, t2);
      con->friction[0] = hyp;
      con->friction[1] = o->mu_tiny;
    } else {
      for (int k = 0; k < 3; k++) { t1[k] = tl[k]; t2[k] = tt[k]; }
      con->friction[0] = mul;
      con->friction[1] = mut > o->mu_tiny ? mut : o->mu_tiny;
    }
    for (int k = 0; k < 3; k++) { fr[3 + k] = t1[k]; fr[6 + k] = t2[k]; }
    if ((o->centre >> w) & 1) {  /* one contact point under the steering axis (override.py, centre_contact) */
      const double* c = d->xpos + 3 * o->wheel_body[w];
      double sa = (con->pos[0] - c[0]) * a[0] + (con->pos[1] - c[1]) * a[1] + (con->pos[2] - c[2]) * a[2];
      for (int k = 0; k < 3; k++) con->pos[k] -= sa * a[k];
    }
    if (o->track_normals && w < 64) {
      double sg = on2 ? 1.0 : -1.0;
      for (int k = 0; k < 3; k++) acc[3 * w + k] += sg * n[k];
    }
    edited++;
  }
  if (o->track_normals) {
    for (int w = 0; w < nw; w++) {
      double* v = acc + 3 * w;
      double l = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
      if (l > 0) for (int k = 0; k < 3; k++) o->wheel_normal[3 * w + k] = v[k] / l;
    }
  }
  return edited;
}

static void rebuild(const mjModel* m, mjData* d) {
  mj_makeConstraint(m, d);
  mj_island(m, d);
  mj_projectConstraint(m, d);
  mj_referenceConstraint(m, d);
}

/* Truth readout configuration: per-wheel contact sensors (found, force xyz, pos xyz). */
typedef struct {
  const int* sens_adr;  /* (nw) sensordata address of each wheel's contact sensor */
  double* force;        /* (nw, 3) out: [long, lat, normal] of the last step */
  double* ring;         /* (ring_n, nw, 3) moving-average buffer, or NULL */
  double* ring_sum;     /* (nw, 3) running sum of the ring (recomputed exactly at each wrap) */
  int* ring_state;      /* [k, fill] */
  int ring_n, root, flat;
  const int* susp_adr;  /* (nw) qpos address of each suspension slide, or NULL */
  const int* steer_adr; /* (2) qpos address of steer_FL, steer_FR, or NULL */
  int chassis;          /* body id of the chassis */
} rt_truth_t;

/* Wheel axes rows [long, lat, normal] (world) of wheel w at its ground contact. */
static void wheel_axes(const mjData* d, const rt_override_t* o, int flat, int w, double* ax) {
  const double* xm = d->xmat + 9 * o->wheel_body[w];
  double lat[3] = {xm[1], xm[4], xm[7]}, n[3] = {0, 0, 1}, lon[3], up[3];
  if (!flat) { n[0] = o->wheel_normal[3 * w]; n[1] = o->wheel_normal[3 * w + 1]; n[2] = o->wheel_normal[3 * w + 2]; }
  /* ground-contact axes: long = axle x n, lat = n x long (axle projected on the ground), normal n */
  cross(lat, n, lon);
  double s = 1.0 / sqrt(lon[0] * lon[0] + lon[1] * lon[1] + lon[2] * lon[2]);
  lon[0] *= s; lon[1] *= s; lon[2] *= s;
  cross(n, lon, up);
  for (int k = 0; k < 3; k++) { ax[k] = lon[k]; ax[3 + k] = up[k]; ax[6 + k] = n[k]; }
}

/* Full truth of the last step: force (nw,3), slip (nw,2), in-contact (nw), axes (nw,9). */
void rt_truth(const mjModel* m, const mjData* d, const rt_override_t* o, const rt_truth_t* t,
              double* force, double* slip, double* inc, double* axes) {
  const double* c = d->subtree_com + 3 * t->root;
  for (int w = 0; w < o->nw; w++) {
    const double* s = d->sensordata + t->sens_adr[w];
    double* ax = axes + 9 * w;
    wheel_axes(d, o, t->flat, w, ax);
    for (int i = 0; i < 3; i++) force[3 * w + i] = ax[3 * i] * s[1] + ax[3 * i + 1] * s[2] + ax[3 * i + 2] * s[3];
    inc[w] = s[0] > 0 ? 1.0 : 0.0;
    const double* cv = d->cvel + 6 * o->wheel_body[w];
    double r[3] = {s[4] - c[0], s[5] - c[1], s[6] - c[2]}, wr[3];
    cross(cv, r, wr);
    double v[3] = {cv[3] + wr[0], cv[4] + wr[1], cv[5] + wr[2]};
    for (int i = 0; i < 2; i++)
      slip[2 * w + i] = s[0] > 0 ? ax[3 * i] * v[0] + ax[3 * i + 1] * v[1] + ax[3 * i + 2] * v[2] : 0.0;
    const rt_soil_t* S = o->soil;
    if (S && S->on_soil[w]) {  /* a wheel on soil: the soil's force, its wheel-centre frame and slip */
      for (int i = 0; i < 3; i++) force[3 * w + i] = S->force[3 * w + i];
      for (int i = 0; i < 9; i++) ax[i] = S->axes[9 * w + i];
      inc[w] = S->force[3 * w + 2] > 0.0 ? 1.0 : 0.0;
      for (int i = 0; i < 2; i++) slip[2 * w + i] = inc[w] > 0 ? S->slip_vel[2 * w + i] : 0.0;
    }
  }
}

static void record(const mjData* d, const rt_override_t* o, const rt_truth_t* t) {
  for (int w = 0; w < o->nw; w++) {
    const double* s = d->sensordata + t->sens_adr[w];
    double ax[9];
    wheel_axes(d, o, t->flat, w, ax);
    for (int i = 0; i < 3; i++) t->force[3 * w + i] = ax[3 * i] * s[1] + ax[3 * i + 1] * s[2] + ax[3 * i + 2] * s[3];
    if (o->soil && o->soil->on_soil[w])  /* a wheel on soil: the soil's force (Twin._wheel_truth) */
      for (int i = 0; i < 3; i++) t->force[3 * w + i] = o->soil->force[3 * w + i];
  }
  if (t->ring && t->ring_n > 0) {
    int k = t->ring_state[0], nv = 3 * o->nw;
    double* slot = t->ring + nv * k;
    for (int i = 0; i < nv; i++) {
      t->ring_sum[i] += t->force[i] - slot[i];
      slot[i] = t->force[i];
    }
    t->ring_state[0] = (k + 1) % t->ring_n;
    if (t->ring_state[1] < t->ring_n) t->ring_state[1]++;
    if (t->ring_state[0] == 0) {  /* wrap: exact resum, no drift of the running sum */
      for (int i = 0; i < nv; i++) {
        double acc = 0;
        for (int j = 0; j < t->ring_n; j++) acc += t->ring[nv * j + i];
        t->ring_sum[i] = acc;
      }
    }
  }
}

/* mj_step1 of MuJoCo 4.0.1 with the contact edit between collision and the constraint build
   (mj_fwdPosition inlined). Valid without sleeping and without a thread pool (checked by the
   caller, cstep.py); tests/test_twin_friction.py checks it is bitwise mj_step with edit = 0. */
static void step1_fused(const mjModel* m, mjData* d, const rt_override_t* o) {
  mj_checkPos(m, d);
  mj_checkVel(m, d);
  d->flg_energypos = 0;
  mj_fwdKinematics(m, d);
  mj_makeM(m, d);
  mj_factorM(m, d);
  mj_collision(m, d);
  rt_override(m, d, o);
  if (o->soil) {  /* wheels on soil: their rigid contacts leave the constraint build (the wrench after step1) */
    soil_where(d, o->soil);
    soil_exclude(d, o->soil);
  }
  mj_makeConstraint(m, d);
  mj_island(m, d);
  mj_transmission(m, d);
  mj_projectConstraint(m, d);
  mj_sensorPos(m, d);
  if (!d->flg_energypos) {
    if (mjENABLED(mjENBL_ENERGY)) mj_energyPos(m, d);
    else d->energy[0] = d->energy[1] = 0;
  }
  mj_fwdVelocity(m, d);
  mj_sensorVel(m, d);
  if (mjENABLED(mjENBL_ENERGY) && !d->flg_energyvel) mj_energyVel(m, d);
}

/* step1 with the override and, on soil, the soil's wrench (from the state step1 computed: positions,
   cvel, subtree CoM) in xfrc_applied and the rigid contacts of the wheels on soil excluded, as
   Twin._step_one does in Python (override.apply, soil.apply, one rebuild). */
static void step1_edit(const mjModel* m, mjData* d, const rt_override_t* o) {
  if (o->fused) {
    step1_fused(m, d, o);
    if (o->soil) {
      rt_soil_compute(d, o->soil);
      soil_xfrc(d, o->soil);
    }
  } else {
    mj_step1(m, d);
    int e = rt_override(m, d, o);
    if (o->soil) e += rt_soil_apply(d, o->soil);
    if (e) rebuild(m, d);
  }
}

/* nstep physics steps with the override; ctrl and applied forces are held. With t != NULL the
   per-wheel force of every step is recorded (and pushed into the moving-average ring). */
void rt_step(const mjModel* m, mjData* d, const rt_override_t* o, const rt_truth_t* t, int nstep) {
  for (int k = 0; k < nstep; k++) {
    step1_edit(m, d, o);
    mj_step2(m, d);
    if (t) record(d, o, t);
  }
}

/* Record only (after a forward pass). */
void rt_record(const mjData* d, const rt_override_t* o, const rt_truth_t* t) { record(d, o, t); }

/* Forward pass with the override (readouts match what a step uses), no integration. */
void rt_forward(const mjModel* m, mjData* d, const rt_override_t* o) {
  int mem = o->soil ? o->soil->memory : 0;
  if (o->soil) o->soil->memory = 0;  /* a readout presses no rut */
  step1_edit(m, d, o);
  if (o->soil) o->soil->memory = mem;
  mj_fwdActuation(m, d);
  mj_fwdAcceleration(m, d);
  mj_fwdConstraint(m, d);
  mj_sensorAcc(m, d);
}

/* ---- one control hold and the truth readout in one call each ------------------------------ */

/* Inputs of a hold: the held torques, the motor limit and the Ackermann refit window. */
typedef struct {
  const double* u;    /* (8) wheel torques FL..RR, steering torques FL, FR [N m] */
  const double* ack;  /* [centre, step]: the refit is due once |δp - centre| >= step [rad] */
  double* t_start;    /* out: d->time at the start of the last step taken [s] */
  double lim;         /* wheel motor peak torque [N m]; <= 0: none */
  int nu;             /* actuators: 6 drives + 1 or 2 steering */
  int steer_fl;       /* qpos address of δp (steer_FL) */
} rt_hold_t;

/* Up to nstep physics steps with the torques of h held (wheel torques clipped to +/- lim),
   the per-step truth recorded when t != NULL. Before every step after the first the Ackermann
   window is checked as Twin._refit_ackermann does; when a refit is due the hold stops there and
   the number of steps taken is returned (the caller refits and continues). Returns -1, without
   stepping, if a torque is not finite. */
int rt_hold(const mjModel* m, mjData* d, const rt_override_t* o, const rt_truth_t* t,
            const rt_hold_t* h, int nstep) {
  for (int i = 0; i < 8; i++)
    if (!isfinite(h->u[i])) return -1;
  for (int i = 0; i < 6 && i < h->nu; i++) {
    double v = h->u[i];
    if (h->lim > 0) v = v < -h->lim ? -h->lim : (v > h->lim ? h->lim : v);
    d->ctrl[i] = v;
  }
  for (int i = 6; i < h->nu; i++) d->ctrl[i] = h->u[i];
  int k = 0;
  for (; k < nstep; k++) {
    if (k > 0 && !(fabs(d->qpos[h->steer_fl] - h->ack[0]) < h->ack[1])) break;
    *h->t_start = d->time;
    step1_edit(m, d, o);
    mj_step2(m, d);
    if (t) record(d, o, t);
  }
  return k;
}

/* The truth readout of the last step into out, in the order of cstep.READOUT (nw = 6 wheels):
   force (nw,3), force_filtered (nw,3), slip (nw,2), in_contact (nw), wheel_axes (nw,3,3),
   base_pose (4), susp (nw), steer (2), hold_first (nw,3), hold_mean (nw,3), contact_mask (1):
   bit w set when wheel w is in contact.
   force_filtered is the moving average of the ring (the raw force before the ring holds a
   record). The hold fields are the ring's oldest of the last nhold records and their mean
   (the last step's force without a ring). Returns the number of records the hold covers. */
int rt_readout(const mjModel* m, const mjData* d, const rt_override_t* o, const rt_truth_t* t,
               int nhold, double* out) {
  int nw = o->nw, nv = 3 * nw;
  double *force = out, *filt = force + nv, *slip = filt + nv, *inc = slip + 2 * nw, *axes = inc + nw;
  double *pose = axes + 9 * nw, *susp = pose + 4, *steer = susp + nw, *first = steer + 2, *mean = first + nv;
  double* mask = mean + nv;
  rt_truth(m, d, o, t, force, slip, inc, axes);
  int bits = 0;
  for (int w = 0; w < nw; w++) bits |= (inc[w] > 0) << w;
  *mask = bits;
  int fill = t->ring_n > 0 ? t->ring_state[1] : 0;
  for (int i = 0; i < nv; i++) filt[i] = fill ? t->ring_sum[i] / fill : force[i];
  const double* xp = d->xpos + 3 * t->chassis;
  const double* q = d->xquat + 4 * t->chassis;
  pose[0] = xp[0]; pose[1] = xp[1]; pose[2] = xp[2];
  pose[3] = atan2(2.0 * (q[0] * q[3] + q[1] * q[2]), 1.0 - 2.0 * (q[2] * q[2] + q[3] * q[3]));  /* yaw of the body */
  for (int w = 0; w < nw; w++) susp[w] = t->susp_adr ? d->qpos[t->susp_adr[w]] : 0.0;
  for (int i = 0; i < 2; i++) steer[i] = t->steer_adr ? d->qpos[t->steer_adr[i]] : 0.0;
  if (t->ring_n <= 0) {
    for (int i = 0; i < nv; i++) first[i] = mean[i] = force[i];
    return 1;
  }
  int n = t->ring_n, nxt = t->ring_state[0];
  int mh = nhold < fill ? nhold : fill;
  if (mh > n) mh = n;
  if (mh < 1) mh = 1;
  /* the last mh records, oldest first; the mean sums them in that order */
  for (int j = 0; j < mh; j++) {
    const double* r = t->ring + nv * (((nxt - mh + j) % n + n) % n);
    for (int i = 0; i < nv; i++) {
      if (j == 0) first[i] = mean[i] = r[i];
      else mean[i] += r[i];
    }
  }
  for (int i = 0; i < nv; i++) mean[i] /= mh;
  return mh;
}

/* One (model, data) pair with its override, truth and hold configuration and readout block. */
typedef struct {
  const mjModel* m;
  mjData* d;
  const rt_override_t* o;
  const rt_truth_t* t;     /* truth configuration (the readout) */
  const rt_truth_t* trec;  /* the same when every step is recorded, else NULL */
  const rt_hold_t* h;
  double* out;             /* readout block */
} rt_ctx_t;

int rt_hold_ctx(const rt_ctx_t* c, int nstep) { return rt_hold(c->m, c->d, c->o, c->trec, c->h, nstep); }

int rt_readout_ctx(const rt_ctx_t* c, int nhold) { return rt_readout(c->m, c->d, c->o, c->t, nhold, c->out); }

/* ---- the sensors' readout (Twin.sensors without the noise) -------------------------------- */

/* Where each value of the Measurement's buffer comes from (Twin._measurement_gather). */
typedef struct {
  const int* idx;          /* (n) indices into qpos | qvel | sensordata | actuator_force */
  const double* susp_ref;  /* (6) springref of each suspension slide [m] */
  int n;                   /* values of the buffer: rovertrac.measurement.N_ARRAY_VALUES */
  int roll_pitch;          /* offset of roll and pitch in the buffer (computed, not gathered) */
  int susp;                /* offset of the six suspension compressions */
  double g[3];             /* unit vector of the model's gravity (world frame) */
} rt_sens_t;

/* out[0..n): the Measurement's buffer (layout rovertrac.measurement.ARRAY_SLICES); out[n]: the yaw
   of the free joint's quaternion in (-pi, pi] (before Twin.sensors makes it continuous), out[n + 1]:
   the yaw rate. The same operations in the same order as Twin._sensors_py (its reference). */
void rt_sensors(const mjModel* m, const mjData* d, const rt_sens_t* s, double* out) {
  const int nq = m->nq, nv = m->nv, ns = m->nsensordata;
  for (int k = 0; k < s->n; k++) {
    int j = s->idx[k];
    out[k] = j < nq ? d->qpos[j] : j < nq + nv ? d->qvel[j - nq]
           : j < nq + nv + ns ? d->sensordata[j - nq - nv] : d->actuator_force[j - nq - nv - ns];
  }
  const double qw = d->qpos[3], qx = d->qpos[4], qy = d->qpos[5], qz = d->qpos[6];
  const double wx = d->qvel[3], wy = d->qvel[4], wz = d->qvel[5];
  /* R(quat) of the free joint, row by column (the reference's expressions: the same doubles) */
  const double r02 = 2.0 * (qx * qz + qw * qy), r12 = 2.0 * (qy * qz - qw * qx), r22 = 1.0 - 2.0 * (qx * qx + qy * qy);
  const double r01 = 2.0 * (qx * qy - qw * qz), r11 = 1.0 - 2.0 * (qx * qx + qz * qz), r21 = 2.0 * (qy * qz + qw * qx);
  const double r00 = 1.0 - 2.0 * (qy * qy + qz * qz), r10 = 2.0 * (qx * qy + qw * qz), r20 = 2.0 * (qx * qz - qw * qy);
  out[s->n] = atan2(r10, r00);                       /* yaw_of_quat */
  out[s->n + 1] = r20 * wx + r21 * wy + r22 * wz;    /* world z of ω_body: R's third row */
  const double gx = s->g[0], gy = s->g[1], gz = s->g[2];
  const double gbx = r00 * gx + r10 * gy + r20 * gz, gby = r01 * gx + r11 * gy + r21 * gz, gbz = r02 * gx + r12 * gy + r22 * gz;
  double c = gbx < 1.0 ? gbx : 1.0;  /* max(-1.0, min(1.0, gbx)) of Python, NaN included */
  c = c > -1.0 ? c : -1.0;
  out[s->roll_pitch] = atan2(-gby, -gbz);
  out[s->roll_pitch + 1] = asin(c);
  for (int w = 0; w < 6; w++) out[s->susp + w] = out[s->susp + w] - s->susp_ref[w];
}
