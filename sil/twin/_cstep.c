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
} rt_override_t;

static void cross(const double* a, const double* b, double* c) {
  c[0] = a[1] * b[2] - a[2] * b[1];
  c[1] = a[2] * b[0] - a[0] * b[2];
  c[2] = a[0] * b[1] - a[1] * b[0];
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
  }
}

static void record(const mjData* d, const rt_override_t* o, const rt_truth_t* t) {
  for (int w = 0; w < o->nw; w++) {
    const double* s = d->sensordata + t->sens_adr[w];
    double ax[9];
    wheel_axes(d, o, t->flat, w, ax);
    for (int i = 0; i < 3; i++) t->force[3 * w + i] = ax[3 * i] * s[1] + ax[3 * i + 1] * s[2] + ax[3 * i + 2] * s[3];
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

static void step1_edit(const mjModel* m, mjData* d, const rt_override_t* o) {
  if (o->fused) {
    step1_fused(m, d, o);
  } else {
    mj_step1(m, d);
    if (rt_override(m, d, o)) rebuild(m, d);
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
  step1_edit(m, d, o);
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
