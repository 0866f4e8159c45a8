/* CausalFit: the causal Savitzky-Golay update of estimation.CausalSavitzkyGolay.
 *
 * The last `window` samples, the polynomial of `order` fitted by least squares and its first two
 * derivatives at the newest stamp. The weights of the fit evaluated at the window's end, as
 * estimation._EndpointWeights: in u = 2 tau + 1 the normal equations G Y = E^T, G = V^T V,
 * V_kj = u_k^j, E^T_j = (j (2/h), j (j-1) (2/h)^2), solved by the adjugate for 3 unknowns and by
 * Cholesky otherwise, the same arithmetic in the same order; weights = (V Y)^T. When a pivot is
 * not positive, update returns WEIGHTS_NEEDED and the caller supplies weights by the SVD route.
 */
#include <math.h>
#include <string.h>

#include "kernel.h"

static void CausalFit_dealloc(CausalFitObject *self)
{
    for (int k = 0; k < FIT_STATUSES; k++)
        Py_CLEAR(self->statuses[k]);
    PyMem_Free(self->memory);
    Py_TYPE(self)->tp_free((PyObject *)self);
}

/* CausalFit(dof, window, order, statuses=None): statuses, the 3 objects update returns for
 * warming, estimated and weights needed (None: 0, 1, 2). */
static int CausalFit_init(CausalFitObject *self, PyObject *args, PyObject *kwargs)
{
    static char *keywords[] = {"dof", "window", "order", "statuses", NULL};
    int dof, window, order;
    PyObject *statuses = NULL;
    if (refuse_second_init(self->ready, "CausalFit") < 0)
        return -1;
    if (!PyArg_ParseTupleAndKeywords(args, kwargs, "iii|O", keywords, &dof, &window, &order,
                                     &statuses))
        return -1;
    if (dof < 1 || order < 1 || window < order + 1 || window > 100000 || dof > 100000) {
        PyErr_Format(PyExc_ValueError,
                     "expected dof >= 1, order >= 1 and order + 1 <= window <= 100000, got "
                     "dof %d, window %d, order %d", dof, window, order);
        return -1;
    }
    if (take_statuses(statuses, self->statuses, FIT_STATUSES, "statuses") < 0)
        return -1;
    Py_ssize_t p1 = order + 1;
    Py_ssize_t total = window + (Py_ssize_t)window * dof + 2 * window + 2 * window +
                       window * p1 + 2 * p1 * p1 + 2 * p1;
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
    self->ready = 1;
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

int fit_prepare(CausalFitObject *fit, double t)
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

void fit_commit(CausalFitObject *fit, double t, const double *x, double *out)
{
    const int w = fit->window, n = fit->dof;
    memmove(fit->t, fit->t + 1, (w - 1) * sizeof(double));
    memmove(fit->x, fit->x + n, (Py_ssize_t)n * (w - 1) * sizeof(double));
    fit->t[w - 1] = t;
    memcpy(fit->x + (Py_ssize_t)n * (w - 1), x, n * sizeof(double));
    fit->count++;
    apply_weights(fit, out);
}

/* update(t, x, out) -> warming, estimated (d/dt then d2/dt2 into out, 2 dof values), or
 * weights needed: the window's normal equations are singular to rounding, the caller sets the
 * weights (set_weights) and calls estimate(out). Same rules as CausalSavitzkyGolay.update. */
static PyObject *CausalFit_update(CausalFitObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    if (require_init(self->ready, "CausalFit") < 0)
        return NULL;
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
    int status = FIT_WARMING;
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
            status = FIT_WEIGHTS_NEEDED;
            goto done;
        }
    }
    apply_weights(self, outs.buf);
    status = FIT_ESTIMATED;
done:
    PyBuffer_Release(&xs);
    PyBuffer_Release(&outs);
    return status < 0 ? NULL : Py_NewRef(self->statuses[status]);
}

/* set_weights(weights): (2 x W) weights for the current window (after weights needed) */
static PyObject *CausalFit_set_weights(CausalFitObject *self, PyObject *arg)
{
    Py_buffer view;
    if (require_init(self->ready, "CausalFit") < 0)
        return NULL;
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
    if (require_init(self->ready, "CausalFit") < 0)
        return NULL;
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
    if (require_init(self->ready, "CausalFit") < 0)
        return NULL;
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
     "update(t, x, out) -> warming, estimated into out, or weights needed (set_weights)."},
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

PyTypeObject CausalFitType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "manip_kinematics.compiled._kernel.CausalFit",
    .tp_basicsize = sizeof(CausalFitObject),
    .tp_dealloc = (destructor)CausalFit_dealloc,
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "Causal Savitzky-Golay window and weights (see kernel.py).",
    .tp_methods = CausalFit_methods,
    .tp_getset = CausalFit_getset,
    .tp_init = (initproc)CausalFit_init,
    .tp_new = PyType_GenericNew,
};
