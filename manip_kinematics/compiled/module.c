/* The module manip_kinematics.compiled._kernel: the Kernel type (chain.c and reactions.c for
 * Python: every output of outputs.compute_outputs for one sample in one call), the buffer
 * helpers the types share, and the module's constants (ABI, MAX_JOINTS, OUTPUT_FIELDS: the rows
 * of layout.h). The Python face, and the reference the kernel is held to, are in kernel.py.
 */
#include <string.h>

#include "kernel.h"

/* ---- helpers -------------------------------------------------------------------------------- */

static int is_float64(const Py_buffer *view)
{
    const char *f = view->format;
    if (view->itemsize != 8 || f == NULL)
        return 0;
    if (f[0] == '<' || f[0] == '=' || f[0] == '@')
        f++;
    return f[0] == 'd' && f[1] == '\0';
}

int get_doubles(PyObject *obj, Py_buffer *view, int writable, Py_ssize_t count,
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

int take_statuses(PyObject *statuses, PyObject **out, int count, const char *name)
{
    if (statuses != NULL && statuses != Py_None &&
        (!PyTuple_Check(statuses) || PyTuple_GET_SIZE(statuses) != count)) {
        PyErr_Format(PyExc_TypeError, "%s: expected a tuple of %d objects", name, count);
        return -1;
    }
    for (int k = 0; k < count; k++) {
        PyObject *status;
        if (statuses == NULL || statuses == Py_None) {
            status = PyLong_FromLong(k);
            if (status == NULL)
                return -1;
        } else {
            status = Py_NewRef(PyTuple_GET_ITEM(statuses, k));
        }
        Py_XSETREF(out[k], status);
    }
    return 0;
}

int refuse_second_init(int ready, const char *type_name)
{
    if (!ready)
        return 0;
    PyErr_Format(PyExc_TypeError, "%s is initialised once: make a new one", type_name);
    return -1;
}

int require_init(int ready, const char *type_name)
{
    if (ready)
        return 0;
    PyErr_Format(PyExc_TypeError, "%s is not initialised", type_name);
    return -1;
}

/* ---- Kernel --------------------------------------------------------------------------------- */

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
    if (refuse_second_init(self->ready, "Kernel") < 0)
        return -1;
    if (!PyArg_ParseTupleAndKeywords(args, kwargs, "y*OOOOOOO", keywords, &types, &objects[0],
                                     &objects[1], &objects[2], &objects[3], &objects[4],
                                     &objects[5], &objects[6]))
        return -1;
    Py_ssize_t dof = types.len;
    if (dof < 1 || dof > MAX_JOINTS) {
        PyErr_Format(PyExc_ValueError, "prismatic: expected 1 to %d joints, got %zd", MAX_JOINTS,
                     dof);
        goto done;
    }
    for (; held < 7; held++) {
        Py_ssize_t count = widths[held] ? widths[held] * dof : (held == 5 ? 16 : 3);
        if (get_doubles(objects[held], &views[held], 0, count, names[held]) < 0)
            goto done;
    }
    PyMem_Free(self->memory);
    PyMem_Free(self->prismatic);
    self->memory = PyMem_Calloc((size_t)(KERNEL_DOUBLES_PER_JOINT * dof), sizeof(double));
    self->prismatic = PyMem_Calloc((size_t)dof, 1);
    if (self->memory == NULL || self->prismatic == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    self->dof = (int)dof;
    self->size = LAYOUT_SIZE(dof);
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
    for (Py_ssize_t i = 0; i < dof; i++)
        self->prismatic[i] = kinds[i] != 0;
    chain_prepare(self);
    self->ready = 1;
    status = 0;
done:
    for (int k = 0; k < held; k++)
        PyBuffer_Release(&views[k]);
    PyBuffer_Release(&types);
    return status;
}

/* compute(q, qd, qdd, out): one sample, every output into out (layout.h) */
static PyObject *Kernel_compute(KernelObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    if (require_init(self->ready, "Kernel") < 0)
        return NULL;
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
        kernel_compute_one(self, views[0].buf, views[1].buf, views[2].buf, views[3].buf);
    for (int k = 0; k < held; k++)
        PyBuffer_Release(&views[k]);
    if (held < 4)
        return NULL;
    Py_RETURN_NONE;
}

/* compute_many(q, qd, qdd, out[, links]): N samples, (N, n) inputs, (N, size) out, row by row;
 * links (N, n, 12): each link's T_i, its top three rows (3x4 row-major), as the chain computed
 * them for the outputs (the external wrench estimate's frames and Jacobian, with no second
 * pass) */
static PyObject *Kernel_compute_many(KernelObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    if (require_init(self->ready, "Kernel") < 0)
        return NULL;
    if (nargs != 4 && nargs != 5) {
        PyErr_Format(PyExc_TypeError,
                     "compute_many() takes 4 or 5 arguments (q, qd, qdd, out[, links]), got %zd",
                     nargs);
        return NULL;
    }
    static const char *names[] = {"q", "qd", "qdd", "out", "links"};
    Py_buffer views[5];
    int held = 0;
    Py_ssize_t samples = -1;
    for (; held < nargs; held++) {
        if (get_doubles(args[held], &views[held], held >= 3, -1, names[held]) < 0)
            break;
        Py_ssize_t width = held < 3 ? self->dof : held == 3 ? self->size : 12 * self->dof;
        Py_ssize_t count = views[held].len / 8;
        if (count % width != 0 || (samples >= 0 && count / width != samples)) {
            PyErr_Format(PyExc_ValueError, "%s: expected %zd values per sample%s, got %zd values",
                         names[held], width, samples >= 0 ? " for the samples of q" : "", count);
            held++;
            goto fail;
        }
        samples = count / width;
    }
    if (held < nargs)
        goto fail;
    {
        const double *q = views[0].buf, *qd = views[1].buf, *qdd = views[2].buf;
        double *out = views[3].buf, *links = nargs == 5 ? views[4].buf : NULL;
        const int n = self->dof;
        for (Py_ssize_t k = 0; k < samples; k++) {
            kernel_compute_one(self, q + k * n, qd + k * n, qdd + k * n, out + k * self->size);
            if (links != NULL)
                for (int i = 0; i < n; i++) /* T_i: the first 12 of the link's 36 doubles */
                    memcpy(links + (k * n + i) * 12, self->frames + 36 * i, 12 * sizeof(double));
        }
    }
    for (int k = 0; k < held; k++)
        PyBuffer_Release(&views[k]);
    return PyLong_FromSsize_t(samples);
fail:
    for (int k = 0; k < held; k++)
        PyBuffer_Release(&views[k]);
    return NULL;
}

/* the arguments of both wrench fits, (q, residual, out, singular_threshold, max_damping), into
 * objects, threshold and damping; -1 with the error set when they do not parse or fit */
static int parse_wrench_args(KernelObject *self, PyObject *args, PyObject *objects[3],
                             double *threshold, double *damping)
{
    if (require_init(self->ready, "Kernel") < 0 ||
        !PyArg_ParseTuple(args, "OOOdd", &objects[0], &objects[1], &objects[2], threshold,
                          damping))
        return -1;
    if (!(*threshold > 0.0) || !(*damping >= 0.0)) {
        /* PyErr_Format has no float conversions (Python 3.12 refuses %g): format here */
        char message[160];
        PyOS_snprintf(message, sizeof message,
                      "expected singular_threshold > 0 and max_damping >= 0, got %g and %g",
                      *threshold, *damping);
        PyErr_SetString(PyExc_ValueError, message);
        return -1;
    }
    return 0;
}

/* external_wrench(q, residual, out, singular_threshold, max_damping): the wrench fit of one
 * sample (wrench.c) into out (WRENCH_OUT_SIZE(dof) values) */
static PyObject *Kernel_external_wrench(KernelObject *self, PyObject *args)
{
    PyObject *objects[3];
    double threshold, damping;
    if (parse_wrench_args(self, args, objects, &threshold, &damping) < 0)
        return NULL;
    static const char *names[] = {"q", "residual", "out"};
    Py_buffer views[3];
    int held = 0;
    for (; held < 3; held++) {
        Py_ssize_t count = held < 2 ? self->dof : WRENCH_OUT_SIZE(self->dof);
        if (get_doubles(objects[held], &views[held], held == 2, count, names[held]) < 0)
            break;
    }
    double *zeros = held == 3 ? PyMem_Calloc((size_t)self->dof, sizeof(double)) : NULL;
    if (held == 3 && zeros == NULL)
        PyErr_NoMemory();
    if (zeros != NULL) {
        chain_frames(self, views[0].buf, zeros, zeros);
        wrench_fit(self, views[1].buf, threshold, damping, views[2].buf);
        PyMem_Free(zeros);
    }
    for (int k = 0; k < held; k++)
        PyBuffer_Release(&views[k]);
    if (PyErr_Occurred())
        return NULL;
    Py_RETURN_NONE;
}

/* external_wrench_many(q, residual, out, singular_threshold, max_damping) -> N: the wrench fit
 * of N samples, (N, n) q and residual, (N, WRENCH_OUT_SIZE(n)) out, row by row as
 * external_wrench does each */
static PyObject *Kernel_external_wrench_many(KernelObject *self, PyObject *args)
{
    PyObject *objects[3];
    double threshold, damping;
    if (parse_wrench_args(self, args, objects, &threshold, &damping) < 0)
        return NULL;
    static const char *names[] = {"q", "residual", "out"};
    Py_buffer views[3];
    int held = 0;
    Py_ssize_t samples = -1;
    for (; held < 3; held++) {
        if (get_doubles(objects[held], &views[held], held == 2, -1, names[held]) < 0)
            break;
        Py_ssize_t width = held < 2 ? self->dof : WRENCH_OUT_SIZE(self->dof);
        Py_ssize_t count = views[held].len / 8;
        if (count % width != 0 || (samples >= 0 && count / width != samples)) {
            PyErr_Format(PyExc_ValueError, "%s: expected %zd values per sample%s, got %zd values",
                         names[held], width, samples >= 0 ? " for the samples of q" : "", count);
            held++;
            break;
        }
        samples = count / width;
    }
    double *zeros = NULL;
    if (held == 3 && !PyErr_Occurred()) {
        zeros = PyMem_Calloc((size_t)self->dof, sizeof(double));
        if (zeros == NULL)
            PyErr_NoMemory();
    }
    if (zeros != NULL) {
        const double *q = views[0].buf, *residual = views[1].buf;
        double *out = views[2].buf;
        const int n = self->dof;
        for (Py_ssize_t k = 0; k < samples; k++) {
            chain_frames(self, q + k * n, zeros, zeros);
            wrench_fit(self, residual + k * n, threshold, damping,
                       out + k * WRENCH_OUT_SIZE(n));
        }
        PyMem_Free(zeros);
    }
    for (int k = 0; k < held; k++)
        PyBuffer_Release(&views[k]);
    if (PyErr_Occurred())
        return NULL;
    return PyLong_FromSsize_t(samples);
}

static PyMethodDef Kernel_methods[] = {
    {"compute", (PyCFunction)(void (*)(void))Kernel_compute, METH_FASTCALL,
     "compute(q, qd, qdd, out): every output of one sample into out (float64, size values)."},
    {"compute_many", (PyCFunction)(void (*)(void))Kernel_compute_many, METH_FASTCALL,
     "compute_many(q, qd, qdd, out[, links]) -> N: N samples row by row (links: each link's "
     "T_i, top 3x4 rows); returns N."},
    {"external_wrench", (PyCFunction)Kernel_external_wrench, METH_VARARGS,
     "external_wrench(q, residual, out, singular_threshold, max_damping): the wrench fit"},
    {"external_wrench_many", (PyCFunction)Kernel_external_wrench_many, METH_VARARGS,
     "external_wrench_many(q, residual, out, singular_threshold, max_damping) -> N: the wrench "
     "fit of N samples row by row"},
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

PyTypeObject KernelType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "manip_kinematics.compiled._kernel.Kernel",
    .tp_basicsize = sizeof(KernelObject),
    .tp_dealloc = (destructor)Kernel_dealloc,
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "Model constants and work buffers of one robot and payload (see kernel.py).",
    .tp_methods = Kernel_methods,
    .tp_getset = Kernel_getset,
    .tp_init = (initproc)Kernel_init,
    .tp_new = PyType_GenericNew,
};

/* ---- module --------------------------------------------------------------------------------- */

/* layout.h's rows, for OUTPUT_FIELDS */
static const struct {
    const char *name;
    int at, at_per_joint, length, length_per_joint;
} layout_rows[] = {
#define LAYOUT_ROW(name, at, at_per_joint, length, length_per_joint)                            \
    {#name, at, at_per_joint, length, length_per_joint},
    LAYOUT_FIELDS(LAYOUT_ROW)
#undef LAYOUT_ROW
};

/* OUTPUT_FIELDS: ((name, at, at_per_joint, length, length_per_joint), ...) */
static PyObject *output_fields(void)
{
    const Py_ssize_t count = (Py_ssize_t)(sizeof layout_rows / sizeof layout_rows[0]);
    PyObject *table = PyTuple_New(count);
    if (table == NULL)
        return NULL;
    for (Py_ssize_t k = 0; k < count; k++) {
        PyObject *row = Py_BuildValue("(siiii)", layout_rows[k].name, layout_rows[k].at,
                                      layout_rows[k].at_per_joint, layout_rows[k].length,
                                      layout_rows[k].length_per_joint);
        if (row == NULL) {
            Py_DECREF(table);
            return NULL;
        }
        PyTuple_SET_ITEM(table, k, row);
    }
    return table;
}

static struct PyModuleDef kernel_module = {
    PyModuleDef_HEAD_INIT, "manip_kinematics.compiled._kernel",
    "Compiled per-sample kernel of manip_kinematics (see manip_kinematics/compiled/kernel.py).",
    -1, NULL, NULL, NULL, NULL, NULL,
};

PyMODINIT_FUNC PyInit__kernel(void)
{
    if (PyType_Ready(&KernelType) < 0 || PyType_Ready(&CausalFitType) < 0 ||
        PyType_Ready(&FastPathType) < 0 || PyType_Ready(&ObserverType) < 0)
        return NULL;
    PyObject *module = PyModule_Create(&kernel_module);
    if (module == NULL)
        return NULL;
    PyObject *fields = output_fields();
    /* PyModule_AddObjectRef does not steal: nothing to undo on failure but the module */
    int failed = fields == NULL ||
                 PyModule_AddObjectRef(module, "Kernel", (PyObject *)&KernelType) < 0 ||
                 PyModule_AddObjectRef(module, "CausalFit", (PyObject *)&CausalFitType) < 0 ||
                 PyModule_AddObjectRef(module, "StreamFastPath", (PyObject *)&FastPathType) < 0 ||
                 PyModule_AddObjectRef(module, "MomentumObserver",
                                       (PyObject *)&ObserverType) < 0 ||
                 PyModule_AddObjectRef(module, "OUTPUT_FIELDS", fields) < 0 ||
                 PyModule_AddIntConstant(module, "ABI", KERNEL_ABI) < 0 ||
                 PyModule_AddIntConstant(module, "MAX_JOINTS", MAX_JOINTS) < 0;
    Py_XDECREF(fields);
    if (failed) {
        Py_DECREF(module);
        return NULL;
    }
    return module;
}
