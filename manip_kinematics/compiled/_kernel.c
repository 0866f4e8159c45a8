/* The per-input hot path of manip_kinematics in C: every output of outputs.compute_outputs for
 * one sample (matrix-method kinematics, d'Alembert kinetostatics, efforts) in one call (Kernel),
 * and the causal Savitzky-Golay update of estimation.CausalSavitzkyGolay (CausalFit).
 *
 * Plain CPython API and the buffer protocol only (no numpy C API), so one build serves every
 * numpy version. The Python face, the output layout and the reference it is held to are in
 * manip_kinematics/kernel.py; the formulas are those of kinematics.py and kinetostatics.py:
 *
 *   T_i = T_{i-1} A_i,  Td_i = Td_{i-1} A_i + T_{i-1} Ad_i,
 *   Tdd_i = Tdd_{i-1} A_i + 2 Td_{i-1} Ad_i + T_{i-1} Add_i,
 *   A = O J(q), Ad = qd A Lambda, Add = qdd A Lambda + qd^2 A Lambda^2,
 *   [w]x = skew part of Rd R^T, [e]x = skew part of Rdd R^T,
 *   F_i = F_{i+1} + m_i (a_S,i - g),
 *   M_i = M_{i+1} + (O_{i+1} - O_i) x F_{i+1} + (S_i - O_i) x m_i (a_S,i - g)
 *         + I_S,i e_i + w_i x I_S,i w_i,
 *   effort_i = (R_i^T M_i) . z_i (revolute) or (R_i^T F_i) . z_i (prismatic).
 *
 * Matrices are row-major; a frame's 3x4 top rows are stored (the bottom row of T is e4^T, of its
 * derivatives zero). The GIL is held throughout a call, so an object's work buffers are never
 * used by two calls at once.
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <stdint.h>
#include <string.h>

/* Bumped whenever the layout or a signature changes: kernel.py refuses a stale build. */
#define KERNEL_ABI 3
#define GRIPPER_SIZE 40 /* T_M (16), v, a, w, e in base axes, the same in gripper axes (8 x 3) */

/* ---- buffers -------------------------------------------------------------------------------- */

static int is_float64(const Py_buffer *view)
{
    const char *f = view->format;
    if (view->itemsize != 8 || f == NULL)
        return 0;
    if (f[0] == '<' || f[0] == '=' || f[0] == '@')
        f++;
    return f[0] == 'd' && f[1] == '\0';
}

/* A C-contiguous float64 buffer of `count` items (count < 0: any count), else an exception
 * naming `name`. */
static int get_doubles(PyObject *obj, Py_buffer *view, int writable, Py_ssize_t count,
                       const char *name)
{
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(obj, view, flags) < 0) {
        PyErr_Clear();
        PyErr_Format(PyExc_TypeError, "%s: expected a C-contiguous%s float64 array, got %.80s",
                     name, writable ? " writable" : "", Py_TYPE(obj)->tp_name);
        return -1;
    }
    if (!is_float64(view)) {
        PyErr_Format(PyExc_TypeError, "%s: expected float64 items, got format '%s'", name,
                     view->format ? view->format : "B");
        PyBuffer_Release(view);
        return -1;
    }
    if (count >= 0 && view->len != count * 8) {
        PyErr_Format(PyExc_ValueError, "%s: expected %zd values, got %zd", name, count,
                     view->len / 8);
        PyBuffer_Release(view);
        return -1;
    }
    return 0;
}

/* ---- small matrix helpers ------------------------------------------------------------------- */

/* out (3x4) = x (top 3 rows of a 4x4) @ y (4x4) */
static inline void top_times(const double *x, const double *y, double *out)
{
    for (int r = 0; r < 3; r++) {
        const double *xr = x + 4 * r;
        for (int c = 0; c < 4; c++)
            out[4 * r + c] =
                xr[0] * y[c] + xr[1] * y[4 + c] + xr[2] * y[8 + c] + xr[3] * y[12 + c];
    }
}

/* out (3x4) += scale * x (3x4 top rows) @ y (4x4) */
static inline void top_times_add(const double *x, const double *y, double scale, double *out)
{
    for (int r = 0; r < 3; r++) {
        const double *xr = x + 4 * r;
        for (int c = 0; c < 4; c++)
            out[4 * r + c] +=
                scale * (xr[0] * y[c] + xr[1] * y[4 + c] + xr[2] * y[8 + c] + xr[3] * y[12 + c]);
    }
}

/* vee of the skew part of a R^T, with a and R the 3x3 blocks of 3x4 rows:
 * m = a R^T, vee(m) = 0.5 (m_21 - m_12, m_02 - m_20, m_10 - m_01) */
static inline void vee_times_transpose(const double *a, const double *rot, double *out)
{
#define M(i, j) (a[4 * (i)] * rot[4 * (j)] + a[4 * (i) + 1] * rot[4 * (j) + 1] + \
                 a[4 * (i) + 2] * rot[4 * (j) + 2])
    out[0] = 0.5 * (M(2, 1) - M(1, 2));
    out[1] = 0.5 * (M(0, 2) - M(2, 0));
    out[2] = 0.5 * (M(1, 0) - M(0, 1));
#undef M
}

/* out = R x and out = R^T x for the 3x3 block R of 3x4 rows */
static inline void rotate(const double *rot, const double *x, double *out)
{
    for (int r = 0; r < 3; r++)
        out[r] = rot[4 * r] * x[0] + rot[4 * r + 1] * x[1] + rot[4 * r + 2] * x[2];
}

static inline void rotate_back(const double *rot, const double *x, double *out)
{
    for (int c = 0; c < 3; c++)
        out[c] = rot[c] * x[0] + rot[4 + c] * x[1] + rot[8 + c] * x[2];
}

static inline void cross_add(const double *a, const double *b, double *out)
{
    out[0] += a[1] * b[2] - a[2] * b[1];
    out[1] += a[2] * b[0] - a[0] * b[2];
    out[2] += a[0] * b[1] - a[1] * b[0];
}

static inline void symmetric_times(const double *m, const double *x, double *out)
{
    for (int r = 0; r < 3; r++)
        out[r] = m[3 * r] * x[0] + m[3 * r + 1] * x[1] + m[3 * r + 2] * x[2];
}

/* ---- Kernel --------------------------------------------------------------------------------- */

typedef struct {
    PyObject_HEAD
    int dof;
    Py_ssize_t size;  /* doubles written per sample: GRIPPER_SIZE + 13 dof */
    double *memory;   /* one block: the model constants, then the work buffers */
    unsigned char *prismatic;
    /* per joint: O, O Lambda, O Lambda^2 (4x4 each), axis z (3); per link: mass, com c (3),
     * inertia I about the COM (3x3), all in link axes, the payload lumped in */
    double *origin, *origin_l, *origin_l2, *axis, *mass, *com, *inertia;
    double gripper[16], gravity[3];
    double *frames; /* work: per link [T (3x4), Td (3x4), Tdd (3x4)] = 36 doubles */
} KernelObject;

static void Kernel_dealloc(KernelObject *self)
{
    PyMem_Free(self->memory);
    PyMem_Free(self->prismatic);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

/* Kernel(prismatic: bytes (n), origins (n*16), axes (n*3), masses (n), coms (n*3),
 *        inertias (n*9), gripper (16), gravity (3)) */
static int Kernel_init(KernelObject *self, PyObject *args, PyObject *kwargs)
{
    static char *keywords[] = {"prismatic", "origins", "axes", "masses", "coms", "inertias",
                               "gripper", "gravity", NULL};
    Py_buffer types;
    PyObject *objects[7];
    static const char *names[] = {"origins", "axes", "masses", "coms", "inertias", "gripper",
                                  "gravity"};
    static const int widths[] = {16, 3, 1, 3, 9, 0, 0};
    Py_buffer views[7];
    int held = 0, status = -1;
    if (!PyArg_ParseTupleAndKeywords(args, kwargs, "y*OOOOOOO", keywords, &types, &objects[0],
                                     &objects[1], &objects[2], &objects[3], &objects[4],
                                     &objects[5], &objects[6]))
        return -1;
    Py_ssize_t dof = types.len;
    if (dof < 1 || dof > 4096) {
        PyErr_Format(PyExc_ValueError, "prismatic: expected 1 to 4096 joints, got %zd", dof);
        goto done;
    }
    for (; held < 7; held++) {
        Py_ssize_t count = widths[held] ? widths[held] * dof : (held == 5 ? 16 : 3);
        if (get_doubles(objects[held], &views[held], 0, count, names[held]) < 0)
            goto done;
    }
    PyMem_Free(self->memory);
    PyMem_Free(self->prismatic);
    self->dof = (int)dof;
    self->size = GRIPPER_SIZE + 13 * dof;
    Py_ssize_t per_joint = 16 * 3 + 3 + 1 + 3 + 9 + 36;
    self->memory = PyMem_Calloc((size_t)(per_joint * dof), sizeof(double));
    self->prismatic = PyMem_Calloc((size_t)dof, 1);
    if (self->memory == NULL || self->prismatic == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    double *p = self->memory;
    self->origin = p; p += 16 * dof;
    self->origin_l = p; p += 16 * dof;
    self->origin_l2 = p; p += 16 * dof;
    self->axis = p; p += 3 * dof;
    self->mass = p; p += dof;
    self->com = p; p += 3 * dof;
    self->inertia = p; p += 9 * dof;
    self->frames = p;
    memcpy(self->origin, views[0].buf, 16 * dof * sizeof(double));
    memcpy(self->axis, views[1].buf, 3 * dof * sizeof(double));
    memcpy(self->mass, views[2].buf, dof * sizeof(double));
    memcpy(self->com, views[3].buf, 3 * dof * sizeof(double));
    memcpy(self->inertia, views[4].buf, 9 * dof * sizeof(double));
    memcpy(self->gripper, views[5].buf, 16 * sizeof(double));
    memcpy(self->gravity, views[6].buf, 3 * sizeof(double));
    const unsigned char *kinds = types.buf;
    for (Py_ssize_t i = 0; i < dof; i++) {
        /* Lambda = [[ [z]x, 0 ], [0, 0]] (revolute) or [[0, z], [0, 0]] (prismatic) */
        double generator[16] = {0.0};
        const double *z = self->axis + 3 * i;
        self->prismatic[i] = kinds[i] != 0;
        if (self->prismatic[i]) {
            generator[3] = z[0];
            generator[7] = z[1];
            generator[11] = z[2];
        } else {
            generator[1] = -z[2], generator[2] = z[1];
            generator[4] = z[2], generator[6] = -z[0];
            generator[8] = -z[1], generator[9] = z[0];
        }
        const double *o = self->origin + 16 * i;
        double *ol = self->origin_l + 16 * i, *ol2 = self->origin_l2 + 16 * i;
        for (int r = 0; r < 4; r++)
            for (int c = 0; c < 4; c++) {
                double sum = 0.0;
                for (int k = 0; k < 4; k++)
                    sum += o[4 * r + k] * generator[4 * k + c];
                ol[4 * r + c] = sum;
            }
        for (int r = 0; r < 4; r++)
            for (int c = 0; c < 4; c++) {
                double sum = 0.0;
                for (int k = 0; k < 4; k++)
                    sum += ol[4 * r + k] * generator[4 * k + c];
                ol2[4 * r + c] = sum;
            }
    }
    status = 0;
done:
    for (int k = 0; k < held; k++)
        PyBuffer_Release(&views[k]);
    PyBuffer_Release(&types);
    return status;
}

/* The link frames and their derivatives into self->frames. */
static void chain(KernelObject *self, const double *q, const double *qd, const double *qdd)
{
    static const double identity_rows[12] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0};
    static const double zero_rows[12] = {0};
    double a[16], al[16], ad[16], add[16];
    const double *t_prev = identity_rows, *td_prev = zero_rows, *tdd_prev = zero_rows;
    for (int i = 0; i < self->dof; i++) {
        const double *o = self->origin + 16 * i, *ol = self->origin_l + 16 * i;
        const double *ol2 = self->origin_l2 + 16 * i;
        const double v = qd[i], v2 = qd[i] * qd[i], w = qdd[i];
        if (self->prismatic[i]) {
            /* A = O + q O Lambda, A Lambda = O Lambda, A Lambda^2 = 0 */
            for (int k = 0; k < 16; k++) {
                a[k] = o[k] + q[i] * ol[k];
                ad[k] = v * ol[k];
                add[k] = w * ol[k];
            }
        } else {
            /* A = O + s O L + (1 - c) O L^2, A L = c O L + s O L^2, A L^2 = c O L^2 - s O L */
            const double s = sin(q[i]), c = cos(q[i]);
            for (int k = 0; k < 16; k++) {
                a[k] = o[k] + s * ol[k] + (1.0 - c) * ol2[k];
                al[k] = c * ol[k] + s * ol2[k];
                ad[k] = v * al[k];
                add[k] = w * al[k] + v2 * (c * ol2[k] - s * ol[k]);
            }
        }
        double *t = self->frames + 36 * i, *td = t + 12, *tdd = t + 24;
        top_times(t_prev, a, t);
        top_times(td_prev, a, td);
        top_times_add(t_prev, ad, 1.0, td);
        top_times(tdd_prev, a, tdd);
        top_times_add(td_prev, ad, 2.0, tdd);
        top_times_add(t_prev, add, 1.0, tdd);
        t_prev = t, td_prev = td, tdd_prev = tdd;
    }
}

/* Gripper outputs (GRIPPER_SIZE doubles) from the last link's frames. */
static void gripper(const KernelObject *self, double *out)
{
    const double *t = self->frames + 36 * (self->dof - 1), *td = t + 12, *tdd = t + 24;
    const double *g = self->gripper;
    double *pose = out;
    top_times(t, g, pose); /* T_M = T_n G */
    pose[12] = pose[13] = pose[14] = 0.0;
    pose[15] = 1.0;
    double point[4] = {g[3], g[7], g[11], 1.0};
    double *vectors = out + 16; /* v, a, w, e in base axes, then in gripper axes */
    for (int r = 0; r < 3; r++) {
        double v = 0.0, acc = 0.0;
        for (int k = 0; k < 4; k++) {
            v += td[4 * r + k] * point[k];
            acc += tdd[4 * r + k] * point[k];
        }
        vectors[r] = v;       /* v_M = Td_n [g; 1] */
        vectors[3 + r] = acc; /* a_M = Tdd_n [g; 1] */
    }
    vee_times_transpose(td, t, vectors + 6);   /* [w]x = Rd R^T */
    vee_times_transpose(tdd, t, vectors + 9);  /* e = vee(Rdd R^T) */
    /* pose is 4x4 row-major; its rotation block read as 3x4 rows: stride 4 */
    for (int k = 0; k < 4; k++)
        rotate_back(pose, vectors + 3 * k, vectors + 12 + 3 * k); /* R_M^T x */
}

/* Reactions and efforts (13 dof doubles) from the link frames. */
static void reactions(const KernelObject *self, double *out)
{
    const int n = self->dof;
    double *force = out, *moment = out + 3 * n, *force_local = out + 6 * n;
    double *moment_local = out + 9 * n, *effort = out + 12 * n;
    const double *gravity = self->gravity;
    double f_next[3] = {0.0, 0.0, 0.0}, m_next[3] = {0.0, 0.0, 0.0}, o_next[3] = {0.0, 0.0, 0.0};
    for (int i = n - 1; i >= 0; i--) {
        const double *t = self->frames + 36 * i, *td = t + 12, *tdd = t + 24;
        const double *c = self->com + 3 * i, *inertia = self->inertia + 9 * i;
        const double m = self->mass[i];
        const double origin[3] = {t[3], t[7], t[11]};
        double omega[3], epsilon[3], lever[3], accel[3], weighted[3];
        vee_times_transpose(td, t, omega);
        vee_times_transpose(tdd, t, epsilon);
        rotate(t, c, lever); /* S_i - O_i = R_i c_i */
        rotate(tdd, c, accel);
        for (int k = 0; k < 3; k++) /* m_i (a_S,i - g) = -(m_i g + F_in,i) */
            weighted[k] = m * (accel[k] + tdd[4 * k + 3] - gravity[k]);
        /* I_S eps + w x I_S w, with I_S = R I R^T: rotated to link axes and back */
        double w_link[3], e_link[3], iw_link[3], ie_link[3], iw[3], ie[3];
        rotate_back(t, omega, w_link);
        rotate_back(t, epsilon, e_link);
        symmetric_times(inertia, w_link, iw_link);
        symmetric_times(inertia, e_link, ie_link);
        rotate(t, iw_link, iw);
        rotate(t, ie_link, ie);
        double *f = force + 3 * i, *mo = moment + 3 * i;
        double arm[3];
        for (int k = 0; k < 3; k++) {
            f[k] = f_next[k] + weighted[k]; /* F_i = F_{i+1} - m_i g - F_in,i */
            mo[k] = m_next[k] + ie[k];
            arm[k] = o_next[k] - origin[k];
        }
        /* M_i = M_{i+1} + (O_{i+1} - O_i) x F_{i+1} - (S_i - O_i) x (m_i g + F_in,i) - M_in,i */
        if (i < n - 1)
            cross_add(arm, f_next, mo);
        cross_add(lever, weighted, mo);
        cross_add(omega, iw, mo);
        rotate_back(t, f, force_local + 3 * i);
        rotate_back(t, mo, moment_local + 3 * i);
        const double *z = self->axis + 3 * i;
        const double *along = self->prismatic[i] ? force_local + 3 * i : moment_local + 3 * i;
        effort[i] = along[0] * z[0] + along[1] * z[1] + along[2] * z[2];
        memcpy(f_next, f, sizeof f_next);
        memcpy(m_next, mo, sizeof m_next);
        memcpy(o_next, origin, sizeof o_next);
    }
}

static void compute_one(KernelObject *self, const double *q, const double *qd, const double *qdd,
                        double *out)
{
    chain(self, q, qd, qdd);
    gripper(self, out);
    reactions(self, out + GRIPPER_SIZE);
}

/* compute(q, qd, qdd, out): one sample, every output into out (layout in kernel.py) */
static PyObject *Kernel_compute(KernelObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs != 4) {
        PyErr_Format(PyExc_TypeError, "compute() takes 4 arguments (q, qd, qdd, out), got %zd",
                     nargs);
        return NULL;
    }
    static const char *names[] = {"q", "qd", "qdd", "out"};
    Py_buffer views[4];
    int held = 0;
    for (; held < 4; held++) {
        Py_ssize_t count = held < 3 ? self->dof : self->size;
        if (get_doubles(args[held], &views[held], held == 3, count, names[held]) < 0)
            break;
    }
    if (held == 4)
        compute_one(self, views[0].buf, views[1].buf, views[2].buf, views[3].buf);
    for (int k = 0; k < held; k++)
        PyBuffer_Release(&views[k]);
    if (held < 4)
        return NULL;
    Py_RETURN_NONE;
}

/* compute_many(q, qd, qdd, out): N samples, (N, n) inputs, (N, size) out, row by row */
static PyObject *Kernel_compute_many(KernelObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs != 4) {
        PyErr_Format(PyExc_TypeError,
                     "compute_many() takes 4 arguments (q, qd, qdd, out), got %zd", nargs);
        return NULL;
    }
    static const char *names[] = {"q", "qd", "qdd", "out"};
    Py_buffer views[4];
    int held = 0;
    Py_ssize_t samples = -1;
    for (; held < 4; held++) {
        if (get_doubles(args[held], &views[held], held == 3, -1, names[held]) < 0)
            break;
        Py_ssize_t width = held < 3 ? self->dof : self->size;
        Py_ssize_t count = views[held].len / 8;
        if (count % width != 0 || (samples >= 0 && count / width != samples)) {
            PyErr_Format(PyExc_ValueError, "%s: expected %zd values per sample%s, got %zd values",
                         names[held], width, samples >= 0 ? " for the samples of q" : "", count);
            held++;
            goto fail;
        }
        samples = count / width;
    }
    {
        const double *q = views[0].buf, *qd = views[1].buf, *qdd = views[2].buf;
        double *out = views[3].buf;
        const int n = self->dof;
        for (Py_ssize_t k = 0; k < samples; k++)
            compute_one(self, q + k * n, qd + k * n, qdd + k * n, out + k * self->size);
    }
    for (int k = 0; k < 4; k++)
        PyBuffer_Release(&views[k]);
    return PyLong_FromSsize_t(samples);
fail:
    for (int k = 0; k < held; k++)
        PyBuffer_Release(&views[k]);
    return NULL;
}

static PyMethodDef Kernel_methods[] = {
    {"compute", (PyCFunction)(void (*)(void))Kernel_compute, METH_FASTCALL,
     "compute(q, qd, qdd, out): every output of one sample into out (float64, size values)."},
    {"compute_many", (PyCFunction)(void (*)(void))Kernel_compute_many, METH_FASTCALL,
     "compute_many(q, qd, qdd, out) -> N: N samples row by row; returns N."},
    {NULL, NULL, 0, NULL},
};

static PyObject *Kernel_get_dof(KernelObject *self, void *closure)
{
    (void)closure;
    return PyLong_FromLong(self->dof);
}

static PyObject *Kernel_get_size(KernelObject *self, void *closure)
{
    (void)closure;
    return PyLong_FromSsize_t(self->size);
}

static PyGetSetDef Kernel_getset[] = {
    {"dof", (getter)Kernel_get_dof, NULL, "joints", NULL},
    {"size", (getter)Kernel_get_size, NULL, "doubles written per sample", NULL},
    {NULL, NULL, NULL, NULL, NULL},
};

static PyTypeObject KernelType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "manip_kinematics._kernel.Kernel",
    .tp_basicsize = sizeof(KernelObject),
    .tp_dealloc = (destructor)Kernel_dealloc,
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "Model constants and work buffers of one robot and payload (see kernel.py).",
    .tp_methods = Kernel_methods,
    .tp_getset = Kernel_getset,
    .tp_init = (initproc)Kernel_init,
    .tp_new = PyType_GenericNew,
};

/* ---- CausalFit: the causal Savitzky-Golay update (estimation.CausalSavitzkyGolay) ----------- */

/* The weights of the fit evaluated at the window's end, as estimation._EndpointWeights: in
 * u = 2 tau + 1 the normal equations G Y = E^T, G = V^T V, V_kj = u_k^j, E^T_j = (j (2/h),
 * j (j-1) (2/h)^2), solved by the adjugate for 3 unknowns and by Cholesky otherwise, the same
 * arithmetic in the same order; weights = (V Y)^T. Returns 0 when a pivot is not positive (the
 * caller then supplies weights by the SVD route). */

typedef struct {
    PyObject_HEAD
    int dof, window, order;
    Py_ssize_t count;  /* samples taken since the last reset */
    int weights_valid; /* the cached weights are for cached_offsets */
    double *memory;
    double *t, *x;            /* window stamps (W), samples (W x dof), newest last */
    double *offsets, *cached; /* t - t_newest, and the offsets the weights are for (W each) */
    double *weights;          /* (2 x W): d/dt, d2/dt2 */
    double *vandermonde;      /* (W x (p+1)) */
    double *gram, *lower, *solution; /* (p+1)^2, (p+1)^2, (p+1) x 2 */
} CausalFitObject;

static void CausalFit_dealloc(CausalFitObject *self)
{
    PyMem_Free(self->memory);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

static int CausalFit_init(CausalFitObject *self, PyObject *args, PyObject *kwargs)
{
    static char *keywords[] = {"dof", "window", "order", NULL};
    int dof, window, order;
    if (!PyArg_ParseTupleAndKeywords(args, kwargs, "iii", keywords, &dof, &window, &order))
        return -1;
    if (dof < 1 || order < 1 || window < order + 1 || window > 100000 || dof > 100000) {
        PyErr_Format(PyExc_ValueError,
                     "expected dof >= 1, order >= 1 and order + 1 <= window <= 100000, got "
                     "dof %d, window %d, order %d", dof, window, order);
        return -1;
    }
    Py_ssize_t p1 = order + 1;
    Py_ssize_t total = window + (Py_ssize_t)window * dof + 2 * window + 2 * window +
                       window * p1 + 2 * p1 * p1 + 2 * p1;
    PyMem_Free(self->memory);
    self->memory = PyMem_Calloc((size_t)total, sizeof(double));
    if (self->memory == NULL) {
        PyErr_NoMemory();
        return -1;
    }
    self->dof = dof, self->window = window, self->order = order;
    self->count = 0, self->weights_valid = 0;
    double *p = self->memory;
    self->t = p; p += window;
    self->x = p; p += (Py_ssize_t)window * dof;
    self->offsets = p; p += window;
    self->cached = p; p += window;
    self->weights = p; p += 2 * window;
    self->vandermonde = p; p += window * p1;
    self->gram = p; p += p1 * p1;
    self->lower = p; p += p1 * p1;
    self->solution = p;
    return 0;
}

/* G Y = B for 3 unknowns by the adjugate (estimation._symmetric_3x3_solve) */
static int solve_3x3(const double *g, const double *b, double floor, double *y)
{
    const double a = g[0], bb = g[1], c = g[2], d = g[4], e = g[5], f = g[8];
    const double minor = a * d - bb * bb;
    const double cof_a = d * f - e * e, cof_b = c * e - bb * f, cof_c = bb * e - c * d;
    const double det = a * cof_a + bb * cof_b + c * cof_c;
    if (!(minor > floor * a && det > floor * minor))
        return 0;
    const double cof_d = a * f - c * c, cof_e = bb * c - a * e;
    const double inverse[3][3] = {{cof_a, cof_b, cof_c}, {cof_b, cof_d, cof_e},
                                  {cof_c, cof_e, minor}};
    for (int r = 0; r < 3; r++)
        for (int col = 0; col < 2; col++)
            y[2 * r + col] = (inverse[r][0] * b[col] + inverse[r][1] * b[2 + col] +
                              inverse[r][2] * b[4 + col]) / det;
    return 1;
}

/* G Y = B by Cholesky (estimation._cholesky_solve); y holds B on entry */
static int solve_cholesky(const double *g, int size, double floor, double *lower, double *y)
{
    for (int i = 0; i < size; i++) {
        for (int j = 0; j <= i; j++) {
            double value = g[size * i + j];
            for (int k = 0; k < j; k++)
                value -= lower[size * i + k] * lower[size * j + k];
            if (i == j) {
                if (!(value > floor))
                    return 0;
                lower[size * i + i] = sqrt(value);
            } else {
                lower[size * i + j] = value / lower[size * j + j];
            }
        }
    }
    for (int i = 0; i < size; i++) { /* L Z = B */
        for (int k = 0; k < i; k++)
            for (int c = 0; c < 2; c++)
                y[2 * i + c] -= lower[size * i + k] * y[2 * k + c];
        for (int c = 0; c < 2; c++)
            y[2 * i + c] /= lower[size * i + i];
    }
    for (int i = size - 1; i >= 0; i--) { /* L^T Y = Z */
        for (int k = i + 1; k < size; k++)
            for (int c = 0; c < 2; c++)
                y[2 * i + c] -= lower[size * k + i] * y[2 * k + c];
        for (int c = 0; c < 2; c++)
            y[2 * i + c] /= lower[size * i + i];
    }
    return 1;
}

static int endpoint_weights(CausalFitObject *self, double span)
{
    const int w = self->window, p1 = self->order + 1;
    double *v = self->vandermonde;
    const double scale = 2.0 / span;
    for (int k = 0; k < w; k++) {
        double u = self->offsets[k] * scale;
        u += 1.0;
        v[p1 * k] = 1.0;
        v[p1 * k + 1] = u;
        for (int j = 2; j < p1; j++)
            v[p1 * k + j] = v[p1 * k + j - 1] * u;
    }
    for (int i = 0; i < p1; i++) /* G = V^T V, summed over the window in order */
        for (int j = 0; j < p1; j++) {
            double sum = 0.0;
            for (int k = 0; k < w; k++)
                sum += v[p1 * k + i] * v[p1 * k + j];
            self->gram[p1 * i + j] = sum;
        }
    double *y = self->solution;
    for (int j = 0; j < p1; j++) {
        y[2 * j] = (double)j * scale;
        y[2 * j + 1] = (double)(j * (j - 1)) * scale * scale;
    }
    const double floor = 1e-12 * self->gram[0];
    int solved;
    if (p1 == 3) {
        double rhs[6];
        memcpy(rhs, y, sizeof rhs);
        solved = solve_3x3(self->gram, rhs, floor, y);
    } else {
        solved = solve_cholesky(self->gram, p1, floor, self->lower, y);
    }
    if (!solved)
        return 0;
    for (int k = 0; k < w; k++) /* weights = (V Y)^T */
        for (int c = 0; c < 2; c++) {
            double sum = 0.0;
            for (int j = 0; j < p1; j++)
                sum += v[p1 * k + j] * y[2 * j + c];
            self->weights[w * c + k] = sum;
        }
    return 1;
}

/* derivatives (2 x dof) = weights (2 x W) @ x (W x dof) */
static void apply_weights(const CausalFitObject *self, double *out)
{
    const int w = self->window, n = self->dof;
    for (int c = 0; c < 2; c++)
        for (int j = 0; j < n; j++) {
            double sum = 0.0;
            for (int k = 0; k < w; k++)
                sum += self->weights[w * c + k] * self->x[n * k + j];
            out[n * c + j] = sum;
        }
}

/* update(t, x, out) -> 0 warming, 1 estimates in out (d/dt then d2/dt2, 2 dof values),
 * 2 the window's normal equations are singular to rounding: the caller sets the weights
 * (set_weights) and calls estimate(out). Same rules as CausalSavitzkyGolay.update. */
static PyObject *CausalFit_update(CausalFitObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs != 3) {
        PyErr_Format(PyExc_TypeError, "update() takes 3 arguments (t, x, out), got %zd", nargs);
        return NULL;
    }
    const double t = PyFloat_AsDouble(args[0]);
    if (t == -1.0 && PyErr_Occurred())
        return NULL;
    Py_buffer xs, outs;
    if (get_doubles(args[1], &xs, 0, self->dof, "x") < 0)
        return NULL;
    if (get_doubles(args[2], &outs, 1, 2 * self->dof, "out") < 0) {
        PyBuffer_Release(&xs);
        return NULL;
    }
    const double *x = xs.buf;
    int finite = isfinite(t);
    for (int j = 0; j < self->dof; j++)
        finite = finite && isfinite(x[j]);
    long status = 0;
    if (!finite) {
        PyErr_SetString(PyExc_ValueError, "t and x must be finite");
        status = -1;
        goto done;
    }
    const int w = self->window, n = self->dof;
    if (self->count && t == self->t[w - 1]) {
        memcpy(self->x + (Py_ssize_t)n * (w - 1), x, n * sizeof(double)); /* merge */
    } else {
        if (self->count && t < self->t[w - 1])
            self->count = 0; /* time went backwards: start again */
        memmove(self->t, self->t + 1, (w - 1) * sizeof(double));
        memmove(self->x, self->x + n, (Py_ssize_t)n * (w - 1) * sizeof(double));
        self->t[w - 1] = t;
        memcpy(self->x + (Py_ssize_t)n * (w - 1), x, n * sizeof(double));
        self->count++;
    }
    if (self->count < w)
        goto done;
    for (int k = 0; k < w; k++)
        self->offsets[k] = self->t[k] - self->t[w - 1];
    if (!self->weights_valid || memcmp(self->offsets, self->cached, w * sizeof(double)) != 0) {
        memcpy(self->cached, self->offsets, w * sizeof(double));
        self->weights_valid = endpoint_weights(self, -self->offsets[0]);
        if (!self->weights_valid) {
            status = 2;
            goto done;
        }
    }
    apply_weights(self, outs.buf);
    status = 1;
done:
    PyBuffer_Release(&xs);
    PyBuffer_Release(&outs);
    return status < 0 ? NULL : PyLong_FromLong(status);
}

/* set_weights(weights): (2 x W) weights for the current window (after update returned 2) */
static PyObject *CausalFit_set_weights(CausalFitObject *self, PyObject *arg)
{
    Py_buffer view;
    if (get_doubles(arg, &view, 0, 2 * self->window, "weights") < 0)
        return NULL;
    memcpy(self->weights, view.buf, 2 * self->window * sizeof(double));
    self->weights_valid = 1;
    PyBuffer_Release(&view);
    Py_RETURN_NONE;
}

static PyObject *CausalFit_estimate(CausalFitObject *self, PyObject *arg)
{
    Py_buffer view;
    if (!self->weights_valid || self->count < self->window) {
        PyErr_SetString(PyExc_RuntimeError, "estimate(): no weights for a full window");
        return NULL;
    }
    if (get_doubles(arg, &view, 1, 2 * self->dof, "out") < 0)
        return NULL;
    apply_weights(self, view.buf);
    PyBuffer_Release(&view);
    Py_RETURN_NONE;
}

static PyObject *CausalFit_reset(CausalFitObject *self, PyObject *unused)
{
    (void)unused;
    self->count = 0;
    Py_RETURN_NONE;
}

/* the window's stamp offsets from the newest stamp (W values), for the SVD fallback */
static PyObject *CausalFit_offsets(CausalFitObject *self, PyObject *unused)
{
    (void)unused;
    PyObject *list = PyList_New(self->window);
    if (list == NULL)
        return NULL;
    for (int k = 0; k < self->window; k++) {
        PyObject *value = PyFloat_FromDouble(self->t[k] - self->t[self->window - 1]);
        if (value == NULL) {
            Py_DECREF(list);
            return NULL;
        }
        PyList_SET_ITEM(list, k, value);
    }
    return list;
}

static PyObject *CausalFit_get_count(CausalFitObject *self, void *closure)
{
    (void)closure;
    return PyLong_FromSsize_t(self->count < self->window ? self->count : self->window);
}

static PyMethodDef CausalFit_methods[] = {
    {"update", (PyCFunction)(void (*)(void))CausalFit_update, METH_FASTCALL,
     "update(t, x, out) -> 0 warming, 1 estimated into out, 2 weights needed (set_weights)."},
    {"set_weights", (PyCFunction)CausalFit_set_weights, METH_O, "set_weights(weights (2 x W))"},
    {"estimate", (PyCFunction)CausalFit_estimate, METH_O, "estimate(out): weights @ window"},
    {"reset", (PyCFunction)CausalFit_reset, METH_NOARGS, "forget every sample"},
    {"offsets", (PyCFunction)CausalFit_offsets, METH_NOARGS, "stamp offsets of the window"},
    {NULL, NULL, 0, NULL},
};

static PyGetSetDef CausalFit_getset[] = {
    {"count", (getter)CausalFit_get_count, NULL, "samples held, at most window", NULL},
    {NULL, NULL, NULL, NULL, NULL},
};

static PyTypeObject CausalFitType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "manip_kinematics._kernel.CausalFit",
    .tp_basicsize = sizeof(CausalFitObject),
    .tp_dealloc = (destructor)CausalFit_dealloc,
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "Causal Savitzky-Golay window and weights (see kernel.py).",
    .tp_methods = CausalFit_methods,
    .tp_getset = CausalFit_getset,
    .tp_init = (initproc)CausalFit_init,
    .tp_new = PyType_GenericNew,
};

/* ---- StreamFastPath ------------------------------------------------------------------------- */

/* The common input in one call: a JointState of the layout of the last accepted one, while the
 * stream is warm and steady (kernel.StreamFastPath arms it from the Python JointStream, whose
 * arrays and fits it updates in place). push() applies stream.py's rules for that case only:
 *
 *   time = stamp > 0, last + 1 < time <= last + reset_gap (not late, same, backwards or a gap);
 *   every configured position finite, |q| <= max_abs_position; velocity NaN (absent) or
 *   |qd| <= max_abs_velocity, with the NaN pattern of the fits in use; effort NaN or
 *   |effort| <= max_abs_effort; every configured joint in the message (so all are fresh);
 *   the fits in use warm, their new weights non-singular;
 *
 * then merges, updates the fits (CausalFit arithmetic), computes the outputs (compute_one) and
 * writes them and the stamp into the serialized output buffer. Anything else returns DECLINED
 * before any state changes; the Python stream then takes the message and names the reason. */

enum { FAST_DECLINED = 0, FAST_PUBLISH = 1, FAST_ESTIMATE_NON_FINITE = 2,
       FAST_OUTPUT_NON_FINITE = 3 };

typedef struct {
    PyObject_HEAD
    KernelObject *kernel;
    CausalFitObject *positions, *velocities;
    PyObject *buffer_obj;   /* the serialized output messages (uint8, writable) */
    unsigned char *buffer;
    Py_ssize_t buffer_size;
    int n;
    Py_ssize_t *memory_i;   /* one block of indices, below */
    Py_ssize_t *slots, *sources, *finite, *stamps;
    Py_ssize_t slot_count, finite_count, stamp_count;
    double max_position, max_velocity, max_effort;
    long long reset_gap;
    double *work;           /* source (size + 2 n), estimates (4 n), q, qd, qdd (3 n) */
    /* armed state */
    int armed, any_measured, any_estimated;
    Py_ssize_t size, key_count, position_offset, velocity_offset, effort_offset;
    Py_ssize_t velocity_count, effort_count;
    Py_ssize_t *keys;       /* key slices (2 per slice), then rows (n) */
    Py_ssize_t *rows;
    PyObject *key;          /* bytes */
    unsigned char *mask;    /* n */
    PyObject *merged[4];    /* q, qd, measured, time */
    double *q, *qd;
    long long *time;
    long long origin, last_time;
} FastPathObject;

static void FastPath_disarm(FastPathObject *self)
{
    self->armed = 0;
    Py_CLEAR(self->key);
    for (int k = 0; k < 4; k++)
        Py_CLEAR(self->merged[k]);
    PyMem_Free(self->keys);
    PyMem_Free(self->mask);
    self->keys = NULL, self->rows = NULL, self->mask = NULL;
}

static void FastPath_dealloc(FastPathObject *self)
{
    FastPath_disarm(self);
    Py_CLEAR(self->kernel);
    Py_CLEAR(self->positions);
    Py_CLEAR(self->velocities);
    Py_CLEAR(self->buffer_obj);
    PyMem_Free(self->memory_i);
    PyMem_Free(self->work);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

/* int64 values of a bytes object (native order) into `out`; their count, or -1 */
static Py_ssize_t int64s(PyObject *data, Py_ssize_t *out, Py_ssize_t room, const char *name)
{
    if (!PyBytes_Check(data) || PyBytes_GET_SIZE(data) % 8 != 0 ||
        PyBytes_GET_SIZE(data) / 8 > room) {
        PyErr_Format(PyExc_ValueError, "%s: expected bytes of at most %zd int64", name, room);
        return -1;
    }
    Py_ssize_t count = PyBytes_GET_SIZE(data) / 8;
    for (Py_ssize_t k = 0; k < count; k++) {
        long long value;
        memcpy(&value, PyBytes_AS_STRING(data) + 8 * k, 8);
        out[k] = (Py_ssize_t)value;
    }
    return count;
}

/* StreamFastPath(kernel, positions, velocities, buffer, slots, sources, finite, stamps,
 *                max_abs_position, max_abs_velocity, max_abs_effort, reset_gap_ns)
 * slots: float64 index in buffer of each output double; sources: its index in
 * [outputs (size) | q (n) | qd (n)]; finite: the output indices that must be finite; stamps:
 * byte offset of each header's stamp.sec (int64 bytes each). */
static int FastPath_init(FastPathObject *self, PyObject *args, PyObject *kwargs)
{
    (void)kwargs;
    PyObject *kernel, *positions, *velocities, *buffer, *slots, *sources, *finite, *stamps;
    double max_position, max_velocity, max_effort;
    long long reset_gap;
    if (!PyArg_ParseTuple(args, "O!O!O!OSSSSdddL", &KernelType, &kernel, &CausalFitType,
                          &positions, &CausalFitType, &velocities, &buffer, &slots, &sources,
                          &finite, &stamps, &max_position, &max_velocity, &max_effort,
                          &reset_gap))
        return -1;
    KernelObject *k = (KernelObject *)kernel;
    CausalFitObject *p = (CausalFitObject *)positions, *v = (CausalFitObject *)velocities;
    if (p->dof != k->dof || v->dof != k->dof) {
        PyErr_SetString(PyExc_ValueError, "the fits and the kernel differ in dof");
        return -1;
    }
    Py_buffer view;
    if (PyObject_GetBuffer(buffer, &view, PyBUF_C_CONTIGUOUS | PyBUF_WRITABLE) < 0)
        return -1;
    self->buffer = view.buf, self->buffer_size = view.len;
    PyBuffer_Release(&view); /* the object is kept, and a numpy array's data does not move */
    Py_ssize_t total = PyBytes_GET_SIZE(slots) / 8 + PyBytes_GET_SIZE(sources) / 8 +
                       PyBytes_GET_SIZE(finite) / 8 + PyBytes_GET_SIZE(stamps) / 8 + 4;
    PyMem_Free(self->memory_i);
    PyMem_Free(self->work);
    self->memory_i = PyMem_Calloc((size_t)total, sizeof(Py_ssize_t));
    self->work = PyMem_Calloc((size_t)(k->size + 9 * k->dof), sizeof(double));
    if (self->memory_i == NULL || self->work == NULL) {
        PyErr_NoMemory();
        return -1;
    }
    Py_ssize_t *at = self->memory_i;
    self->slots = at;
    if ((self->slot_count = int64s(slots, at, total, "slots")) < 0)
        return -1;
    at += self->slot_count;
    self->sources = at;
    if (int64s(sources, at, total, "sources") != self->slot_count) {
        if (!PyErr_Occurred())
            PyErr_SetString(PyExc_ValueError, "sources: one per slot");
        return -1;
    }
    at += self->slot_count;
    self->finite = at;
    if ((self->finite_count = int64s(finite, at, total, "finite")) < 0)
        return -1;
    at += self->finite_count;
    self->stamps = at;
    if ((self->stamp_count = int64s(stamps, at, total, "stamps")) < 0)
        return -1;
    const Py_ssize_t source_size = k->size + 2 * k->dof;
    for (Py_ssize_t i = 0; i < self->slot_count; i++)
        if (self->slots[i] < 0 || 8 * (self->slots[i] + 1) > self->buffer_size ||
            self->sources[i] < 0 || self->sources[i] >= source_size) {
            PyErr_Format(PyExc_ValueError, "slot %zd or its source out of range", i);
            return -1;
        }
    for (Py_ssize_t i = 0; i < self->finite_count; i++)
        if (self->finite[i] < 0 || self->finite[i] >= k->size) {
            PyErr_Format(PyExc_ValueError, "finite index %zd out of range", i);
            return -1;
        }
    for (Py_ssize_t i = 0; i < self->stamp_count; i++)
        if (self->stamps[i] < 0 || self->stamps[i] + 8 > self->buffer_size) {
            PyErr_Format(PyExc_ValueError, "stamp offset %zd out of range", i);
            return -1;
        }
    Py_INCREF(kernel), Py_INCREF(positions), Py_INCREF(velocities), Py_INCREF(buffer);
    Py_XSETREF(self->kernel, k);
    Py_XSETREF(self->positions, p);
    Py_XSETREF(self->velocities, v);
    Py_XSETREF(self->buffer_obj, buffer);
    self->n = k->dof;
    self->max_position = max_position, self->max_velocity = max_velocity;
    self->max_effort = max_effort, self->reset_gap = reset_gap;
    FastPath_disarm(self);
    return 0;
}

/* arm(size, key, key_slices, position_offset, velocity_offset, effort_offset, velocity_count,
 *     effort_count, rows, mask, q, qd, measured, time, origin, last_time)
 * rows: the message index of each configured joint (int64 bytes, n); mask: measured-velocity
 * flags (n bytes); q, qd (float64), measured (bool), time (int64): the stream's merged arrays. */
static PyObject *FastPath_arm(FastPathObject *self, PyObject *args)
{
    Py_ssize_t size, position_offset, velocity_offset, effort_offset, velocity_count,
        effort_count;
    PyObject *key, *slices, *rows, *mask, *arrays[4];
    long long origin, last_time;
    if (!PyArg_ParseTuple(args, "nSSnnnnnSSOOOOLL", &size, &key, &slices, &position_offset,
                          &velocity_offset, &effort_offset, &velocity_count, &effort_count,
                          &rows, &mask, &arrays[0], &arrays[1], &arrays[2], &arrays[3], &origin,
                          &last_time))
        return NULL;
    FastPath_disarm(self);
    const int n = self->n;
    const Py_ssize_t slice_values = PyBytes_GET_SIZE(slices) / 8;
    self->keys = PyMem_Calloc((size_t)(slice_values + n + 1), sizeof(Py_ssize_t));
    self->mask = PyMem_Calloc((size_t)n, 1);
    if (self->keys == NULL || self->mask == NULL)
        return PyErr_NoMemory();
    if (int64s(slices, self->keys, slice_values, "key_slices") < 0)
        return NULL;
    self->rows = self->keys + slice_values;
    if (int64s(rows, self->rows, n, "rows") != n || PyBytes_GET_SIZE(mask) != n) {
        if (!PyErr_Occurred())
            PyErr_SetString(PyExc_ValueError, "rows and mask: one per joint");
        return NULL;
    }
    Py_ssize_t key_length = 0;
    for (Py_ssize_t k = 0; k + 1 < slice_values; k += 2) {
        Py_ssize_t a = self->keys[k], b = self->keys[k + 1];
        if (a < 0 || b < a || b > size) {
            PyErr_SetString(PyExc_ValueError, "key slice out of range");
            return NULL;
        }
        key_length += b - a;
    }
    if (key_length != PyBytes_GET_SIZE(key) || slice_values % 2) {
        PyErr_SetString(PyExc_ValueError, "key: the bytes of the key slices");
        return NULL;
    }
    Py_ssize_t counts[3] = {n, velocity_count, effort_count};
    Py_ssize_t offsets[3] = {position_offset, velocity_offset, effort_offset};
    Py_ssize_t width = 0;
    for (int k = 0; k < n; k++)
        width = self->rows[k] + 1 > width ? self->rows[k] + 1 : width;
    for (int f = 0; f < 3; f++)
        if (counts[f] && (offsets[f] < 0 || offsets[f] + 8 * width > size)) {
            PyErr_SetString(PyExc_ValueError, "value offsets out of range");
            return NULL;
        }
    const Py_ssize_t itemsizes[4] = {8, 8, 1, 8};
    void *pointers[4];
    for (int k = 0; k < 4; k++) {
        Py_buffer view;
        if (PyObject_GetBuffer(arrays[k], &view, PyBUF_C_CONTIGUOUS | PyBUF_WRITABLE) < 0)
            return NULL;
        int ok = view.len == n * itemsizes[k] && view.itemsize == itemsizes[k];
        pointers[k] = view.buf;
        PyBuffer_Release(&view);
        if (!ok) {
            PyErr_Format(PyExc_ValueError, "merged array %d: expected %d items", k, n);
            return NULL;
        }
    }
    memcpy(self->mask, PyBytes_AS_STRING(mask), (size_t)n);
    self->any_measured = self->any_estimated = 0;
    for (int k = 0; k < n; k++) {
        self->any_measured |= self->mask[k] != 0;
        self->any_estimated |= self->mask[k] == 0;
    }
    for (int k = 0; k < 4; k++) {
        Py_INCREF(arrays[k]);
        self->merged[k] = arrays[k];
    }
    Py_INCREF(key);
    self->key = key;
    self->q = pointers[0], self->qd = pointers[1], self->time = pointers[3];
    self->size = size, self->key_count = slice_values / 2;
    self->position_offset = position_offset, self->velocity_offset = velocity_offset;
    self->effort_offset = effort_offset;
    self->velocity_count = velocity_count, self->effort_count = effort_count;
    self->origin = origin, self->last_time = last_time;
    self->armed = 1;
    Py_RETURN_NONE;
}

static PyObject *FastPath_disarm_method(FastPathObject *self, PyObject *unused)
{
    (void)unused;
    FastPath_disarm(self);
    Py_RETURN_NONE;
}

/* Whether `fit` takes the newest stamp t (no merge, no reset: t after the window) with
 * non-singular weights; computes and caches those weights as CausalFit_update would, without
 * moving the window. */
static int fit_prepare(CausalFitObject *fit, double t)
{
    const int w = fit->window;
    if (fit->count < w || !(t > fit->t[w - 1]))
        return 0;
    for (int k = 0; k < w - 1; k++)
        fit->offsets[k] = fit->t[k + 1] - t;
    fit->offsets[w - 1] = t - t;
    if (!fit->weights_valid || memcmp(fit->offsets, fit->cached, w * sizeof(double)) != 0) {
        memcpy(fit->cached, fit->offsets, w * sizeof(double));
        fit->weights_valid = endpoint_weights(fit, -fit->offsets[0]);
    }
    return fit->weights_valid;
}

/* The window moves on by (t, x); the estimates (2 dof) into out (fit_prepare succeeded). */
static void fit_commit(CausalFitObject *fit, double t, const double *x, double *out)
{
    const int w = fit->window, n = fit->dof;
    memmove(fit->t, fit->t + 1, (w - 1) * sizeof(double));
    memmove(fit->x, fit->x + n, (Py_ssize_t)n * (w - 1) * sizeof(double));
    fit->t[w - 1] = t;
    memcpy(fit->x + (Py_ssize_t)n * (w - 1), x, n * sizeof(double));
    fit->count++;
    apply_weights(fit, out);
}

static inline double read_double(const char *at)
{
    double value;
    memcpy(&value, at, 8);
    return value;
}

/* push(raw: bytes, receive_time: int) -> FAST_* status (see the comment above the type) */
static PyObject *FastPath_push(FastPathObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs != 2 || !PyBytes_CheckExact(args[0]) || !PyLong_CheckExact(args[1])) {
        PyErr_SetString(PyExc_TypeError, "push(raw: bytes, receive_time: int)");
        return NULL;
    }
    if (!self->armed || PyBytes_GET_SIZE(args[0]) != self->size)
        return PyLong_FromLong(FAST_DECLINED);
    const char *raw = PyBytes_AS_STRING(args[0]);
    const char *key = PyBytes_AS_STRING(self->key);
    for (Py_ssize_t k = 0; k < self->key_count; k++) {
        Py_ssize_t a = self->keys[2 * k], b = self->keys[2 * k + 1];
        if (memcmp(raw + a, key, (size_t)(b - a)) != 0)
            return PyLong_FromLong(FAST_DECLINED);
        key += b - a;
    }
    int32_t sec;
    uint32_t nanosec;
    memcpy(&sec, raw + 4, 4);
    memcpy(&nanosec, raw + 8, 4);
    const long long time = (long long)sec * 1000000000LL + (long long)nanosec;
    const long long step = time - self->last_time;
    /* zero (receive time used) and negative stamps, late, backwards and same-stamp messages,
     * gaps, and a second beyond int32 (rclpy cannot stamp the outputs) go the Python way */
    if (time <= 0 || step <= 1 || step > self->reset_gap ||
        time / 1000000000LL > 2147483647LL || time - self->origin >= (1LL << 53))
        return PyLong_FromLong(FAST_DECLINED);
    const int n = self->n;
    double *source = self->work, *estimates = source + self->kernel->size + 2 * n;
    double *q = estimates + 4 * n, *qd = q + n, *qdd = qd + n;
    const char *positions = raw + self->position_offset;
    for (int c = 0; c < n; c++) {
        q[c] = read_double(positions + 8 * self->rows[c]);
        if (!(fabs(q[c]) <= self->max_position)) /* NaN and inf fail too */
            return PyLong_FromLong(FAST_DECLINED);
    }
    const char *velocities = raw + self->velocity_offset;
    for (int c = 0; c < n; c++) {
        double value = self->velocity_count ? read_double(velocities + 8 * self->rows[c]) : NAN;
        int measured = !isnan(value);
        if (measured != (self->mask[c] != 0) || (measured && !(fabs(value) <= self->max_velocity)))
            return PyLong_FromLong(FAST_DECLINED);
        qd[c] = measured ? value : self->qd[c];
    }
    if (self->effort_count) {
        const char *efforts = raw + self->effort_offset;
        for (int c = 0; c < n; c++) {
            double value = read_double(efforts + 8 * self->rows[c]);
            if (!isnan(value) && !(fabs(value) <= self->max_effort))
                return PyLong_FromLong(FAST_DECLINED);
        }
    }
    /* seconds from the estimators' origin, as (time - origin) / NS_PER_S: both exact doubles */
    const double t = (double)(time - self->origin) / 1e9;
    if ((self->any_measured && !fit_prepare(self->velocities, t)) ||
        (self->any_estimated && !fit_prepare(self->positions, t)))
        return PyLong_FromLong(FAST_DECLINED);
    /* accepted: merge (every configured joint is in the message), then the fits in use */
    memcpy(self->q, q, n * sizeof(double));
    memcpy(self->qd, qd, n * sizeof(double));
    for (int c = 0; c < n; c++)
        self->time[c] = time;
    self->last_time = time;
    double *from_velocities = estimates, *from_positions = estimates + 2 * n;
    if (self->any_measured)
        fit_commit(self->velocities, t, qd, from_velocities);
    if (self->any_estimated)
        fit_commit(self->positions, t, q, from_positions);
    int finite = 1;
    for (int c = 0; c < n; c++) {
        if (!self->mask[c]) {
            qd[c] = from_positions[c];
            qdd[c] = from_positions[n + c];
        } else {
            qdd[c] = from_velocities[c];
        }
        /* stream.py tests the sum of qd and qdd; with |values| bounded (limits, stamps >= 2 ns
         * apart) no sum of finite ones overflows, so this is the same test */
        finite = finite && isfinite(qd[c]) && isfinite(qdd[c]);
    }
    if (!finite)
        return PyLong_FromLong(FAST_ESTIMATE_NON_FINITE);
    const Py_ssize_t size = self->kernel->size;
    compute_one(self->kernel, q, qd, qdd, source);
    memcpy(source + size, q, n * sizeof(double));
    memcpy(source + size + n, qd, n * sizeof(double));
    for (Py_ssize_t i = 0; i < self->finite_count; i++)
        if (!isfinite(source[self->finite[i]]))
            return PyLong_FromLong(FAST_OUTPUT_NON_FINITE);
    for (Py_ssize_t i = 0; i < self->slot_count; i++)
        memcpy(self->buffer + 8 * self->slots[i], source + self->sources[i], 8);
    const uint32_t stamp[2] = {(uint32_t)(time / 1000000000LL), (uint32_t)(time % 1000000000LL)};
    for (Py_ssize_t i = 0; i < self->stamp_count; i++)
        memcpy(self->buffer + self->stamps[i], stamp, 8);
    return PyLong_FromLong(FAST_PUBLISH);
}

static PyObject *FastPath_get_armed(FastPathObject *self, void *closure)
{
    (void)closure;
    return PyBool_FromLong(self->armed);
}

static PyObject *FastPath_get_last_time(FastPathObject *self, void *closure)
{
    (void)closure;
    return PyLong_FromLongLong(self->last_time);
}

static PyMethodDef FastPath_methods[] = {
    {"push", (PyCFunction)(void (*)(void))FastPath_push, METH_FASTCALL,
     "push(raw, receive_time) -> 0 declined, 1 published into the buffer, 2 estimate not "
     "finite, 3 outputs not finite"},
    {"arm", (PyCFunction)FastPath_arm, METH_VARARGS, "arm(...): the stream's steady state"},
    {"disarm", (PyCFunction)FastPath_disarm_method, METH_NOARGS, "decline every push"},
    {NULL, NULL, 0, NULL},
};

static PyGetSetDef FastPath_getset[] = {
    {"armed", (getter)FastPath_get_armed, NULL, "whether push can take a message", NULL},
    {"last_time", (getter)FastPath_get_last_time, NULL, "ns, time of the newest taken", NULL},
    {NULL, NULL, NULL, NULL, NULL},
};

static PyTypeObject FastPathType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "manip_kinematics._kernel.StreamFastPath",
    .tp_basicsize = sizeof(FastPathObject),
    .tp_dealloc = (destructor)FastPath_dealloc,
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "One common JointState through the stream, the kernel and the output bytes.",
    .tp_methods = FastPath_methods,
    .tp_getset = FastPath_getset,
    .tp_init = (initproc)FastPath_init,
    .tp_new = PyType_GenericNew,
};

/* ---- module --------------------------------------------------------------------------------- */

static struct PyModuleDef kernel_module = {
    PyModuleDef_HEAD_INIT, "manip_kinematics._kernel",
    "Compiled per-sample kernel of manip_kinematics (see manip_kinematics/kernel.py).", -1,
    NULL, NULL, NULL, NULL, NULL,
};

PyMODINIT_FUNC PyInit__kernel(void)
{
    if (PyType_Ready(&KernelType) < 0 || PyType_Ready(&CausalFitType) < 0 ||
        PyType_Ready(&FastPathType) < 0)
        return NULL;
    PyObject *module = PyModule_Create(&kernel_module);
    if (module == NULL)
        return NULL;
    Py_INCREF(&KernelType);
    Py_INCREF(&CausalFitType);
    Py_INCREF(&FastPathType);
    if (PyModule_AddObject(module, "Kernel", (PyObject *)&KernelType) < 0 ||
        PyModule_AddObject(module, "CausalFit", (PyObject *)&CausalFitType) < 0 ||
        PyModule_AddObject(module, "StreamFastPath", (PyObject *)&FastPathType) < 0 ||
        PyModule_AddIntConstant(module, "ABI", KERNEL_ABI) < 0 ||
        PyModule_AddIntConstant(module, "GRIPPER_SIZE", GRIPPER_SIZE) < 0) {
        Py_DECREF(&KernelType);
        Py_DECREF(&CausalFitType);
        Py_DECREF(&FastPathType);
        Py_DECREF(module);
        return NULL;
    }
    return module;
}
