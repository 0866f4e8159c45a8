/* MomentumObserver: the generalized momentum observer of method/observer.py, one sample per call,
 * on the link frames of a Kernel (chain.c).
 *
 * The terms (dynamics.momentum_terms: p = sum_i J_i^T h_i, C^T qd = sum_i Jd_i^T h_i,
 * g = -sum_i m_i J_v,i^T g_vec, h_i = [m_i v_S,i; I_i w_i]) with the columns of the centre-of-mass
 * Jacobians written out: joint j turns about z_j = R_j a_j through o_j (revolute) or slides along
 * z_j (prismatic), so J_v,i[:, j] = z_j x (s_i - o_j), J_w,i[:, j] = z_j and their rates
 * zd_j x (s_i - o_j) + z_j x (v_S,i - od_j), zd_j (zd_j = Rd_j a_j, od_j the rate of o_j). Summed
 * over the links after j, with P_j = sum_{i>=j} m_i v_S,i, H_j = sum_{i>=j} s_i x m_i v_S,i +
 * I_i w_i, W_j = sum_{i>=j} m_i g_vec, G_j = sum_{i>=j} s_i x m_i g_vec:
 *
 *   revolute:   p_j = z_j . (H_j - o_j x P_j) + I_a,j qd_j,   g_j = -z_j . (G_j - o_j x W_j),
 *               (C^T qd)_j = zd_j . (H_j - o_j x P_j) - z_j . (od_j x P_j)   (v x m v = 0);
 *   prismatic:  p_j = z_j . P_j + I_a,j qd_j,   g_j = -z_j . W_j,   (C^T qd)_j = zd_j . P_j.
 *
 * (I_a,j: the drive's armature, the rotor's inertia or mass reflected to the joint, a constant
 * diagonal inertia: p = (M + diag(I_a)) qd, and C^T qd and g are unchanged.) One backward
 * pass, O(n). Then the discrete observer of observer.py, joint by joint:
 *
 *   beta_k = tau_k + (C^T qd)_k - g_k,
 *   e_k    = p_k - p_0 - s_{k-1} - dt (beta_{k-1} + beta_k) / 2,
 *   r_k    = K_O e_k / (1 + K_O dt),
 *   s_k    = s_{k-1} + dt (beta_{k-1} + beta_k) / 2 + dt r_k,
 *
 * with its restarts (first sample, reset, stamp backwards, gap, non-finite q or qd: every joint)
 * and stops (a non-finite beta_j: joint j, counted), and the contact detector's hysteresis
 * (ContactDetector: on above high, off below low, a joint not running is not in contact). The
 * drive model (DriveModel.joint_torque_from_effort less friction and offset; its armature is in
 * p) turns a measured effort into tau for push_effort. The Python face is observer.py beside
 * this file.
 */
#include <math.h>
#include <string.h>

#include "kernel.h"
#include "matrix.h"

static void Observer_dealloc(ObserverObject *self)
{
    for (int k = 0; k < CAUSES; k++)
        Py_CLEAR(self->causes[k]);
    Py_CLEAR(self->kernel);
    PyMem_Free(self->memory);
    PyMem_Free(self->flags);
    PyMem_Free(self->stopped);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

/* Every joint's integral starts again at the next sample (_ObserverState()). */
static void clear_integral(ObserverObject *self)
{
    self->has_last = 0;
    for (int j = 0; j < self->n; j++) {
        self->start[j] = self->integral[j] = self->last_known[j] = 0.0;
        self->started[j] = 0;
    }
}

/* n doubles of a buffer into dst; -1 with an exception naming `name` */
static int copy_doubles(PyObject *obj, double *dst, int n, const char *name)
{
    Py_buffer view;
    if (get_doubles(obj, &view, 0, n, name) < 0)
        return -1;
    memcpy(dst, view.buf, (size_t)n * sizeof(double));
    PyBuffer_Release(&view);
    return 0;
}

/* MomentumObserver(kernel, gain (n float64), armature (n float64, I_a >= 0), reset_gap_ns
 * (int > 0), causes (5 objects)) */
static int Observer_init(ObserverObject *self, PyObject *args, PyObject *kwargs)
{
    (void)kwargs;
    PyObject *kernel, *gain, *armature, *causes;
    long long gap;
    if (refuse_second_init(self->ready, "MomentumObserver") < 0)
        return -1;
    if (!PyArg_ParseTuple(args, "O!OOLO!", &KernelType, &kernel, &gain, &armature, &gap,
                          &PyTuple_Type, &causes))
        return -1;
    KernelObject *k = (KernelObject *)kernel;
    if (require_init(k->ready, "Kernel") < 0)
        return -1;
    if (gap <= 0) {
        PyErr_Format(PyExc_ValueError, "reset_gap_ns: expected > 0, got %lld", gap);
        return -1;
    }
    if (take_statuses(causes, self->causes, CAUSES, "causes") < 0)
        return -1;
    const int n = k->dof;
    self->memory = PyMem_Calloc((size_t)(OBSERVER_DOUBLES_PER_JOINT * n), sizeof(double));
    self->flags = PyMem_Calloc((size_t)(OBSERVER_FLAGS_PER_JOINT * n), 1);
    self->stopped = PyMem_Calloc((size_t)n, sizeof(long long));
    if (self->memory == NULL || self->flags == NULL || self->stopped == NULL) {
        PyErr_NoMemory();
        return -1;
    }
    double *p = self->memory;
    double **fields[OBSERVER_DOUBLES_PER_JOINT] = {
        &self->gain, &self->start, &self->integral, &self->last_known, &self->momentum,
        &self->coriolis_transpose, &self->gravity, &self->known, &self->torque, &self->residual,
        &self->high, &self->low, &self->scale, &self->current_offset, &self->coulomb,
        &self->smoothing, &self->viscous, &self->offset, &self->armature, &self->zeros,
        &self->scratch, NULL};
    for (int f = 0; fields[f] != NULL; f++, p += n)
        *fields[f] = p;
    unsigned char *b = self->flags;
    self->started = b, self->running = b + n, self->finite = b + 2 * n, self->on = b + 3 * n;
    self->meaning = b + 4 * n;
    if (copy_doubles(gain, self->gain, n, "gain") < 0 ||
        copy_doubles(armature, self->armature, n, "armature") < 0)
        return -1;
    for (int j = 0; j < n; j++) {
        if (!(isfinite(self->armature[j]) && self->armature[j] >= 0.0)) {
            char message[96];
            PyOS_snprintf(message, sizeof(message),
                          "armature[%d]: expected a finite number >= 0, got %g", j,
                          self->armature[j]);
            PyErr_SetString(PyExc_ValueError, message);
            return -1;
        }
    }
    for (int j = 0; j < n; j++)
        self->scale[j] = self->smoothing[j] = 1.0; /* torque, no friction (set_drive) */
    Py_INCREF(kernel);
    Py_XSETREF(self->kernel, k);
    self->n = n;
    self->reset_gap = gap;
    self->pending = CAUSE_FIRST_SAMPLE;
    clear_integral(self);
    self->ready = 1;
    return 0;
}

/* p = (M + diag(I_a)) qd, C^T qd and g of (q, qd) into self->momentum, coriolis_transpose,
 * gravity (module doc) */
static void observer_terms(ObserverObject *self, const double *q, const double *qd)
{
    KernelObject *k = self->kernel;
    chain_frames(k, q, qd, self->zeros);
    double P[3] = {0.0}, H[3] = {0.0}, W[3] = {0.0}, G[3] = {0.0};
    for (int i = k->dof - 1; i >= 0; i--) {
        const double *t = k->frames + 36 * i, *td = t + 12;
        const double *c = k->com + 3 * i, *a = k->axis + 3 * i;
        const double m = k->mass[i];
        double s[3], v[3], omega[3], w_link[3], iw_link[3], L[3];
        rotate(t, c, s);   /* s_i = R_i c_i + o_i */
        rotate(td, c, v);  /* v_S,i = Rd_i c_i + od_i */
        for (int r = 0; r < 3; r++)
            s[r] += t[4 * r + 3], v[r] += td[4 * r + 3];
        vee_times_transpose(td, t, omega); /* [w_i]x = Rd_i R_i^T */
        rotate_back(t, omega, w_link);
        symmetric_times(k->inertia + 9 * i, w_link, iw_link);
        rotate(t, iw_link, L); /* I_i w_i = R_i I_S,i R_i^T w_i */
        double mv[3], mg[3];
        for (int r = 0; r < 3; r++) {
            mv[r] = m * v[r], mg[r] = m * k->gravity[r];
            P[r] += mv[r], W[r] += mg[r], H[r] += L[r];
        }
        cross_add(s, mv, H);
        cross_add(s, mg, G);
        double z[3], zd[3];
        rotate(t, a, z);   /* z_j = R_j a_j */
        rotate(td, a, zd); /* zd_j = Rd_j a_j */
        if (k->prismatic[i]) {
            self->momentum[i] = z[0] * P[0] + z[1] * P[1] + z[2] * P[2] +
                                self->armature[i] * qd[i];
            self->gravity[i] = -(z[0] * W[0] + z[1] * W[1] + z[2] * W[2]);
            self->coriolis_transpose[i] = zd[0] * P[0] + zd[1] * P[1] + zd[2] * P[2];
            continue;
        }
        const double o[3] = {t[3], t[7], t[11]}, od[3] = {td[3], td[7], td[11]};
        double about[3] = {H[0], H[1], H[2]}, weight[3] = {G[0], G[1], G[2]};
        double minus_o[3] = {-o[0], -o[1], -o[2]}, drift[3] = {0.0, 0.0, 0.0};
        cross_add(minus_o, P, about);  /* H_j - o_j x P_j */
        cross_add(minus_o, W, weight); /* G_j - o_j x W_j */
        cross_add(od, P, drift);       /* od_j x P_j */
        self->momentum[i] = z[0] * about[0] + z[1] * about[1] + z[2] * about[2] +
                            self->armature[i] * qd[i];
        self->gravity[i] = -(z[0] * weight[0] + z[1] * weight[1] + z[2] * weight[2]);
        self->coriolis_transpose[i] = zd[0] * about[0] + zd[1] * about[1] + zd[2] * about[2] -
                                      (z[0] * drift[0] + z[1] * drift[1] + z[2] * drift[2]);
    }
}

/* MomentumObserver.step of observer.py on self->momentum and self->known; the restart cause
 * (CAUSE_*) or -1 */
static int observer_step(ObserverObject *self, long long stamp, int state_finite)
{
    const int n = self->n;
    if (!state_finite) {
        clear_integral(self);
        self->pending = CAUSE_NON_FINITE_STATE;
        for (int j = 0; j < n; j++) {
            self->stopped[j]++;
            self->residual[j] = 0.0;
            self->running[j] = 0;
        }
        return -1;
    }
    int cause = -1;
    if (!self->has_last)
        cause = self->pending;
    else if (stamp < self->last_stamp)
        cause = CAUSE_STAMP_BACKWARDS;
    else if (stamp - self->last_stamp > self->reset_gap)
        cause = CAUSE_GAP;
    if (cause >= 0) {
        self->restarts[cause]++;
        clear_integral(self);
    }
    const double dt = self->has_last ? (double)(stamp - self->last_stamp) / 1e9 : 0.0;
    self->has_last = 1;
    self->last_stamp = stamp;
    for (int j = 0; j < n; j++) {
        const int finite = isfinite(self->known[j]) != 0;
        const double known = finite ? self->known[j] : 0.0;
        const int running = self->started[j] && finite;
        self->stopped[j] += !finite;
        /* e_k = p_k - p_0 - s_{k-1} - dt (beta_{k-1} + beta_k) / 2 */
        const double step = running ? 0.5 * dt * (self->last_known[j] + known) : 0.0;
        const double error = self->momentum[j] - self->start[j] - self->integral[j] - step;
        const double gain = self->gain[j];
        const double r = running ? gain * error / (1.0 + gain * dt) : 0.0;
        self->integral[j] = running ? self->integral[j] + step + dt * r : 0.0;
        if (finite && !self->started[j]) /* starting now: p_0 = p_k */
            self->start[j] = self->momentum[j];
        self->started[j] = (unsigned char)finite;
        self->last_known[j] = known;
        self->residual[j] = r;
        self->running[j] = (unsigned char)running;
    }
    return cause;
}

/* The joint torque a measured effort stands for (DriveModel.joint_torque_from_effort); g(q) of
 * observer_terms for gravity-compensated joints (kernel.h) */
void observer_effort_torque(const ObserverObject *self, const double *effort, double *tau)
{
    for (int j = 0; j < self->n; j++) {
        tau[j] = effort[j];
        if (self->meaning[j] == MEANING_CURRENT)
            tau[j] = self->scale[j] * (effort[j] - self->current_offset[j]);
        else if (self->meaning[j] == MEANING_GRAVITY_COMPENSATED)
            tau[j] = effort[j] + self->gravity[j];
        else if (self->meaning[j] == MEANING_NONE)
            tau[j] = NAN;
    }
}

/* tau of a measured effort less f(qd) and tau_0, as ExternalLoads._observed_torque, into
 * self->torque (the joint torque itself into joint_torque); the armature's I_a qdd is not
 * subtracted: it is in p (observer_terms) */
static void observer_drive(ObserverObject *self, const double *effort, const double *qd,
                           double *joint_torque)
{
    observer_effort_torque(self, effort, joint_torque);
    for (int j = 0; j < self->n; j++) {
        const double friction = self->coulomb[j] * tanh(qd[j] / self->smoothing[j]) +
                                self->viscous[j] * qd[j];
        self->torque[j] = joint_torque[j] - (friction + self->offset[j]);
    }
}

/* The terms and beta = (C^T qd - g) + tau of one sample into self->known, nothing else changed
 * (kernel.h); effort: tau from a measured effort by the drive model (its joint torque into
 * joint_torque, n doubles, when effort) */
int observer_prepare(ObserverObject *self, const double *q, const double *qd, const double *tau,
                     int effort, double *joint_torque)
{
    const int n = self->n;
    int state_finite = 1;
    for (int j = 0; j < n; j++)
        state_finite = state_finite && isfinite(q[j]) && isfinite(qd[j]);
    if (!state_finite)
        return 0;
    observer_terms(self, q, qd);
    if (effort) {
        observer_drive(self, tau, qd, joint_torque);
        tau = self->torque;
    }
    for (int j = 0; j < n; j++) /* (C^T qd - g) + tau, numpy's order */
        self->known[j] = (self->coriolis_transpose[j] - self->gravity[j]) + tau[j];
    return 1;
}

/* The step on the terms of the last observer_prepare that returned 1 (kernel.h) */
int observer_advance(ObserverObject *self, long long stamp)
{
    return observer_step(self, stamp, 1);
}

/* One sample: the terms, beta = tau + C^T qd - g, the step (kernel.h) */
int observer_take(ObserverObject *self, long long stamp, const double *q, const double *qd,
                  const double *tau, int effort)
{
    double *joint_torque = self->scratch;
    return observer_step(self, stamp,
                         observer_prepare(self, q, qd, tau, effort, joint_torque));
}

/* observer_take for Python: the cause object, or None */
static PyObject *observer_push(ObserverObject *self, long long stamp, const double *q,
                               const double *qd, const double *tau, int effort)
{
    int cause = observer_take(self, stamp, q, qd, tau, effort);
    if (cause < 0)
        Py_RETURN_NONE;
    return Py_NewRef(self->causes[cause]);
}

/* push(stamp, q, qd, tau) / push_effort(stamp, q, qd, effort): float64 (n) each */
static PyObject *observer_push_args(ObserverObject *self, PyObject *const *args,
                                    Py_ssize_t nargs, int effort)
{
    if (require_init(self->ready, "MomentumObserver") < 0)
        return NULL;
    if (nargs != 4) {
        PyErr_Format(PyExc_TypeError, "push takes 4 arguments (stamp, q, qd, %s), got %zd",
                     effort ? "effort" : "tau", nargs);
        return NULL;
    }
    long long stamp = PyLong_AsLongLong(args[0]);
    if (stamp == -1 && PyErr_Occurred())
        return NULL;
    static const char *names[] = {"q", "qd", "tau"};
    Py_buffer views[3];
    int held = 0;
    for (; held < 3; held++)
        if (get_doubles(args[held + 1], &views[held], 0, self->n, names[held]) < 0)
            break;
    PyObject *result = NULL;
    if (held == 3)
        result = observer_push(self, stamp, views[0].buf, views[1].buf, views[2].buf, effort);
    for (int k = 0; k < held; k++)
        PyBuffer_Release(&views[k]);
    return result;
}

static PyObject *Observer_push(ObserverObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    return observer_push_args(self, args, nargs, 0);
}

static PyObject *Observer_push_effort(ObserverObject *self, PyObject *const *args,
                                      Py_ssize_t nargs)
{
    return observer_push_args(self, args, nargs, 1);
}

/* terms(q, qd, momentum, coriolis_transpose, gravity): p, C^T qd, g of one sample into the
 * three writable buffers (n each) */
static PyObject *Observer_terms(ObserverObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    if (require_init(self->ready, "MomentumObserver") < 0)
        return NULL;
    if (nargs != 5) {
        PyErr_Format(PyExc_TypeError, "terms takes 5 arguments, got %zd", nargs);
        return NULL;
    }
    static const char *names[] = {"q", "qd", "momentum", "coriolis_transpose", "gravity"};
    Py_buffer views[5];
    int held = 0;
    for (; held < 5; held++)
        if (get_doubles(args[held], &views[held], held >= 2, self->n, names[held]) < 0)
            break;
    if (held == 5) {
        observer_terms(self, views[0].buf, views[1].buf);
        const size_t bytes = (size_t)self->n * sizeof(double);
        memcpy(views[2].buf, self->momentum, bytes);
        memcpy(views[3].buf, self->coriolis_transpose, bytes);
        memcpy(views[4].buf, self->gravity, bytes);
    }
    for (int k = 0; k < held; k++)
        PyBuffer_Release(&views[k]);
    if (held < 5)
        return NULL;
    Py_RETURN_NONE;
}

/* answer(r, running): the last sample's r (float64, n) and running flags (n bytes) */
static PyObject *Observer_answer(ObserverObject *self, PyObject *args)
{
    PyObject *r, *running;
    if (require_init(self->ready, "MomentumObserver") < 0 ||
        !PyArg_ParseTuple(args, "OO", &r, &running))
        return NULL;
    Py_buffer view, flags;
    if (get_doubles(r, &view, 1, self->n, "r") < 0)
        return NULL;
    if (PyObject_GetBuffer(running, &flags, PyBUF_C_CONTIGUOUS | PyBUF_WRITABLE) < 0) {
        PyBuffer_Release(&view);
        return NULL;
    }
    if (flags.len != self->n) {
        PyErr_Format(PyExc_ValueError, "running: expected %d bytes, got %zd", self->n,
                     flags.len);
    } else {
        memcpy(view.buf, self->residual, (size_t)self->n * sizeof(double));
        memcpy(flags.buf, self->running, (size_t)self->n);
    }
    PyBuffer_Release(&view);
    PyBuffer_Release(&flags);
    if (PyErr_Occurred())
        return NULL;
    Py_RETURN_NONE;
}

int observer_detect(ObserverObject *self)
{
    int was = 0, now = 0;
    for (int j = 0; j < self->n; j++) {
        was |= self->on[j];
        const double magnitude = fabs(self->residual[j]);
        const int on = self->on[j] ? magnitude >= self->low[j] : magnitude > self->high[j];
        self->on[j] = (unsigned char)(self->running[j] && on);
        now |= self->on[j];
    }
    const int onset = now && !was;
    self->contacts += onset;
    return onset;
}

/* detect(exceeding) -> onset: ContactDetector.push on the last answer (thresholds set);
 * the joints in contact into exceeding (n bytes) */
static PyObject *Observer_detect(ObserverObject *self, PyObject *exceeding)
{
    if (require_init(self->ready, "MomentumObserver") < 0)
        return NULL;
    if (!self->thresholds_set) {
        PyErr_SetString(PyExc_ValueError, "detect: no thresholds set (set_thresholds)");
        return NULL;
    }
    Py_buffer flags;
    if (PyObject_GetBuffer(exceeding, &flags, PyBUF_C_CONTIGUOUS | PyBUF_WRITABLE) < 0)
        return NULL;
    if (flags.len != self->n) {
        PyErr_Format(PyExc_ValueError, "exceeding: expected %d bytes, got %zd", self->n,
                     flags.len);
        PyBuffer_Release(&flags);
        return NULL;
    }
    const int onset = observer_detect(self);
    memcpy(flags.buf, self->on, (size_t)self->n);
    PyBuffer_Release(&flags);
    return PyBool_FromLong(onset);
}

/* set_thresholds(high, low): float64 (n) each, checked by the caller; leaves contact */
static PyObject *Observer_set_thresholds(ObserverObject *self, PyObject *args)
{
    PyObject *high, *low;
    if (require_init(self->ready, "MomentumObserver") < 0 ||
        !PyArg_ParseTuple(args, "OO", &high, &low))
        return NULL;
    if (copy_doubles(high, self->high, self->n, "high") < 0 ||
        copy_doubles(low, self->low, self->n, "low") < 0)
        return NULL;
    memset(self->on, 0, (size_t)self->n);
    self->thresholds_set = 1;
    Py_RETURN_NONE;
}

/* set_drive(meaning (n bytes: MEANING_*), scale, current_offset, coulomb, smoothing, viscous,
 * offset (float64, n each)): the drive model of push_effort, checked by the caller */
static PyObject *Observer_set_drive(ObserverObject *self, PyObject *args)
{
    Py_buffer meaning;
    PyObject *arrays[6];
    if (require_init(self->ready, "MomentumObserver") < 0 ||
        !PyArg_ParseTuple(args, "y*OOOOOO", &meaning, &arrays[0], &arrays[1], &arrays[2],
                          &arrays[3], &arrays[4], &arrays[5]))
        return NULL;
    double *into[6] = {self->scale, self->current_offset, self->coulomb, self->smoothing,
                       self->viscous, self->offset};
    static const char *names[] = {"scale", "current_offset", "coulomb", "smoothing", "viscous",
                                  "offset"};
    int failed = meaning.len != self->n;
    if (failed)
        PyErr_Format(PyExc_ValueError, "meaning: expected %d bytes, got %zd", self->n,
                     meaning.len);
    for (int f = 0; f < 6 && !failed; f++)
        failed = copy_doubles(arrays[f], into[f], self->n, names[f]) < 0;
    if (!failed)
        memcpy(self->meaning, meaning.buf, (size_t)self->n);
    PyBuffer_Release(&meaning);
    if (failed)
        return NULL;
    Py_RETURN_NONE;
}

static PyObject *Observer_set_gain(ObserverObject *self, PyObject *gain)
{
    if (require_init(self->ready, "MomentumObserver") < 0 ||
        copy_doubles(gain, self->gain, self->n, "gain") < 0)
        return NULL;
    Py_RETURN_NONE;
}

static PyObject *Observer_reset(ObserverObject *self, PyObject *unused)
{
    (void)unused;
    clear_integral(self);
    self->pending = CAUSE_RESET;
    Py_RETURN_NONE;
}

static PyObject *Observer_clear_contact(ObserverObject *self, PyObject *unused)
{
    (void)unused;
    if (self->on != NULL)
        memset(self->on, 0, (size_t)self->n);
    Py_RETURN_NONE;
}

static PyObject *long_longs(const long long *values, int count)
{
    PyObject *tuple = PyTuple_New(count);
    for (int k = 0; tuple != NULL && k < count; k++) {
        PyObject *item = PyLong_FromLongLong(values[k]);
        if (item == NULL) {
            Py_CLEAR(tuple);
            break;
        }
        PyTuple_SET_ITEM(tuple, k, item);
    }
    return tuple;
}

static PyObject *Observer_get_restarts(ObserverObject *self, void *closure)
{
    (void)closure;
    return long_longs(self->restarts, CAUSES);
}

static PyObject *Observer_get_stopped(ObserverObject *self, void *closure)
{
    (void)closure;
    return long_longs(self->stopped, self->ready ? self->n : 0);
}

static PyObject *Observer_get_contacts(ObserverObject *self, void *closure)
{
    (void)closure;
    return PyLong_FromLongLong(self->contacts);
}

static PyMethodDef Observer_methods[] = {
    {"push", (PyCFunction)(void (*)(void))Observer_push, METH_FASTCALL,
     "push(stamp, q, qd, tau) -> the restart cause or None: one sample, tau after the drive "
     "model"},
    {"push_effort", (PyCFunction)(void (*)(void))Observer_push_effort, METH_FASTCALL,
     "push_effort(stamp, q, qd, effort) -> as push, tau from the effort by the drive model"},
    {"terms", (PyCFunction)(void (*)(void))Observer_terms, METH_FASTCALL,
     "terms(q, qd, momentum, coriolis_transpose, gravity): p, C^T qd, g into the buffers"},
    {"answer", (PyCFunction)Observer_answer, METH_VARARGS,
     "answer(r, running): the last sample's r and running flags"},
    {"detect", (PyCFunction)Observer_detect, METH_O,
     "detect(exceeding) -> onset: hysteresis on the last r, the joints in contact"},
    {"set_thresholds", (PyCFunction)Observer_set_thresholds, METH_VARARGS,
     "set_thresholds(high, low)"},
    {"set_drive", (PyCFunction)Observer_set_drive, METH_VARARGS,
     "set_drive(meaning, scale, current_offset, coulomb, smoothing, viscous, offset)"},
    {"set_gain", (PyCFunction)Observer_set_gain, METH_O, "set_gain(gain): K_O per joint"},
    {"reset", (PyCFunction)Observer_reset, METH_NOARGS, "restart at the next sample"},
    {"clear_contact", (PyCFunction)Observer_clear_contact, METH_NOARGS,
     "leave contact on every joint"},
    {NULL, NULL, 0, NULL},
};

static PyObject *Observer_get_exceeding(ObserverObject *self, void *closure)
{
    (void)closure;
    return PyBytes_FromStringAndSize((const char *)self->on, self->ready ? self->n : 0);
}

static PyGetSetDef Observer_getset[] = {
    {"exceeding", (getter)Observer_get_exceeding, NULL,
     "per joint, in contact after the last detect (bytes)", NULL},
    {"restarts", (getter)Observer_get_restarts, NULL, "restarts per cause", NULL},
    {"stopped", (getter)Observer_get_stopped, NULL, "per joint, non-finite samples", NULL},
    {"contacts", (getter)Observer_get_contacts, NULL, "contact onsets", NULL},
    {NULL, NULL, NULL, NULL, NULL},
};

PyTypeObject ObserverType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "manip_kinematics.compiled._kernel.MomentumObserver",
    .tp_basicsize = sizeof(ObserverObject),
    .tp_dealloc = (destructor)Observer_dealloc,
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "The momentum observer of one robot on a Kernel's frames (see observer.py).",
    .tp_methods = Observer_methods,
    .tp_getset = Observer_getset,
    .tp_init = (initproc)Observer_init,
    .tp_new = PyType_GenericNew,
};
