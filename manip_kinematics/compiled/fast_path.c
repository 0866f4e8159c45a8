/* StreamFastPath: the common input in one call. A JointState of the layout of the last accepted
 * one, while the stream is warm and steady (fast_path.StreamFastPath arms it from the Python
 * JointStream's steady state, whose merged arrays and fits it updates in place). push() applies
 * joint_stream.py's rules for that case only:
 *
 *   time = stamp > 0, last + 1 < time <= last + reset_gap (not late, same, backwards or a gap);
 *   every configured position finite, |q| <= max_abs_position; velocity NaN (absent) or
 *   |qd| <= max_abs_velocity, with the NaN pattern of the fits in use; effort NaN or
 *   |effort| <= max_abs_effort; every configured joint in the message (so all are fresh);
 *   the fits in use warm, their new weights non-singular;
 *
 * then merges, updates the fits (CausalFit arithmetic), computes the outputs
 * (kernel_compute_one), writes them and the stamp into the serialized output buffer, and commits
 * the message to the stream: commit(time, receive_time, estimate_finite), the stream's
 * JointStream.commit_sample, which counts it as its push would. Anything else returns DECLINED
 * before any state changes; the Python stream then takes the message and names the reason.
 *
 * Every buffer written through a raw pointer (the output bytes, the stream's merged arrays) is
 * held as a Py_buffer from arm or init until disarm or dealloc, so its memory cannot move or be
 * freed while pointed at (numpy refuses to resize an array with an export).
 *
 * With the momentum observer attached (attach_observer, fast_path.StreamFastPath.
 * attach_observer), the same call takes only inputs with a finite effort for every joint while
 * the observer is steady (thresholds set, every joint running, no restart due) and then, after
 * the kernel: the drive model, external_loads.py's misfit rules, the observer's step on its own
 * state (observer.c), the wrench fit (wrench.c), the contact hysteresis, the friction hint into
 * ExternalLoads' arrays and the bytes of the estimate's and the observer's messages; it commits
 * the sample to ExternalLoads.commit_compiled after the stream's commit. A case found uncommon
 * after the stream's fits moved on (a misfit, a non-finite output, answer or fit) puts the
 * stream and the observer back as they were and returns DECLINED.
 */
#include <math.h>
#include <stdint.h>
#include <string.h>

#include "kernel.h"

/* What push returns: an index into the statuses tuple given to __init__. */
enum { FAST_DECLINED = 0, FAST_PUBLISH = 1, FAST_ESTIMATE_NON_FINITE = 2,
       FAST_OUTPUT_NON_FINITE = 3, FAST_STATUSES = 4 };

/* The stream's merged arrays the C side writes: q, qd (float64), measured (bool), time (int64). */
enum { MERGED_Q = 0, MERGED_QD = 1, MERGED_MEASURED = 2, MERGED_TIME = 3, MERGED_ARRAYS = 4 };

/* An estimate's serialized messages (GivenOutputMessages.slots): float64 items taking
 * row[sources], flag bytes taking flag_row[flag_sources], the stamps' byte offsets. */
typedef struct {
    Py_buffer view;
    Py_ssize_t *memory; /* items, sources, flags, flag_sources, stamps */
    Py_ssize_t *items, *sources, *flags, *flag_sources, *stamps;
    Py_ssize_t count, flag_count, stamp_count;
} ExtraOutput;

/* The observer's output row: [F (3), M (3), q, qd, -r, tau_drive, r] (n each) and its flag row
 * [contact, in contact per joint (n)]: fast_path.py maps the messages' fields onto them. */
#define OBSERVED_ROW(n) (6 + 5 * (n))
#define OBSERVED_FLAGS(n) (1 + (n))
enum { EXTRA_OUTPUTS = 2 };
/* The arrays of ExternalLoads written in place: the last fit (WRENCH_OUT_SIZE(n) + n: the
 * fitted residual), the friction hint's sum and count (n each). */
enum { HELD_FIT = 0, HELD_FRICTION_SUM = 1, HELD_FRICTION_COUNT = 2, OBSERVER_ARRAYS = 3 };
/* external_loads.py's misfit rules and friction hint, then the wrench fit's */
enum { ZERO_MODEL_EFFORT = 0, REST_SPEED = 1, SCALE_MIN_TORQUE = 2, SCALE_BAND = 3,
       STATIC_RESIDUAL_FLOOR = 4, FRICTION_HINT_SPEED = 5, SINGULAR_THRESHOLD = 6,
       MAX_DAMPING = 7, MISFIT_CONSTANTS = 8 };

typedef struct {
    PyObject_HEAD
    int ready;
    KernelObject *kernel;
    CausalFitObject *positions, *velocities;
    PyObject *statuses[FAST_STATUSES];
    PyObject *commit;       /* the stream's commit_sample(time, receive_time, estimate_finite) */
    Py_ssize_t taken;       /* messages taken (any status but DECLINED) */
    Py_buffer buffer_view;  /* the serialized output messages (writable), held until dealloc */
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
    Py_buffer merged[MERGED_ARRAYS]; /* held while armed */
    int merged_held;        /* how many of merged are held */
    double *q, *qd;
    long long *time;
    long long origin, last_time;
    /* the momentum observer, attached (attach_observer) until detach or dealloc */
    ObserverObject *observer;
    PyObject *observed;      /* ExternalLoads.commit_compiled(condition, damping, noise_gain) */
    ExtraOutput extra[EXTRA_OUTPUTS];
    int extra_count;
    Py_buffer held[OBSERVER_ARRAYS]; /* last fit, friction sum, friction count */
    int held_count;
    double constants[MISFIT_CONSTANTS];
    double *observer_work;   /* see attach_observer */
} FastPathObject;

static void FastPath_disarm(FastPathObject *self)
{
    self->armed = 0;
    Py_CLEAR(self->key);
    for (int k = 0; k < self->merged_held; k++)
        PyBuffer_Release(&self->merged[k]);
    self->merged_held = 0;
    self->q = self->qd = NULL, self->time = NULL;
    PyMem_Free(self->keys);
    PyMem_Free(self->mask);
    self->keys = NULL, self->rows = NULL, self->mask = NULL;
}

static void FastPath_detach(FastPathObject *self)
{
    for (int k = 0; k < self->extra_count; k++) {
        PyBuffer_Release(&self->extra[k].view);
        PyMem_Free(self->extra[k].memory);
        self->extra[k].memory = NULL;
    }
    self->extra_count = 0;
    for (int k = 0; k < self->held_count; k++)
        PyBuffer_Release(&self->held[k]);
    self->held_count = 0;
    Py_CLEAR(self->observer);
    Py_CLEAR(self->observed);
    PyMem_Free(self->observer_work);
    self->observer_work = NULL;
}

static void FastPath_dealloc(FastPathObject *self)
{
    FastPath_disarm(self);
    FastPath_detach(self);
    if (self->buffer != NULL)
        PyBuffer_Release(&self->buffer_view);
    for (int k = 0; k < FAST_STATUSES; k++)
        Py_CLEAR(self->statuses[k]);
    Py_CLEAR(self->commit);
    Py_CLEAR(self->kernel);
    Py_CLEAR(self->positions);
    Py_CLEAR(self->velocities);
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

/* A positive number of ns from a Python int; one beyond int64 saturates (no such gap occurs). */
static int positive_ns(PyObject *value, long long *out, const char *name)
{
    int overflow = 0;
    long long ns = PyLong_AsLongLongAndOverflow(value, &overflow);
    if (ns == -1 && PyErr_Occurred())
        return -1;
    if (overflow > 0)
        ns = LLONG_MAX;
    if (overflow < 0 || ns <= 0) {
        PyErr_Format(PyExc_ValueError, "%s: expected an integer number of ns > 0, got %R", name,
                     value);
        return -1;
    }
    *out = ns;
    return 0;
}

/* StreamFastPath(kernel, positions, velocities, buffer, slots, sources, finite, stamps,
 *                max_abs_position, max_abs_velocity, max_abs_effort, reset_gap_ns, statuses,
 *                commit)
 * slots: float64 index in buffer of each output double; sources: its index in
 * [outputs (size) | q (n) | qd (n)]; finite: the output indices that must be finite; stamps:
 * byte offset of each header's stamp.sec (int64 bytes each); reset_gap_ns: a Python int (one
 * beyond int64 means no gap ever resets); statuses: the 4 objects push returns for declined,
 * publish, estimate not finite and output not finite; commit: called with (time, receive_time,
 * estimate_finite) for each message taken, after the state is updated. */
static int FastPath_init(FastPathObject *self, PyObject *args, PyObject *kwargs)
{
    (void)kwargs;
    PyObject *kernel, *positions, *velocities, *buffer, *slots, *sources, *finite, *stamps;
    PyObject *reset_gap, *statuses, *commit;
    double max_position, max_velocity, max_effort;
    if (refuse_second_init(self->ready, "StreamFastPath") < 0)
        return -1;
    if (!PyArg_ParseTuple(args, "O!O!O!OSSSSdddO!O!O", &KernelType, &kernel, &CausalFitType,
                          &positions, &CausalFitType, &velocities, &buffer, &slots, &sources,
                          &finite, &stamps, &max_position, &max_velocity, &max_effort,
                          &PyLong_Type, &reset_gap, &PyTuple_Type, &statuses, &commit))
        return -1;
    if (!PyCallable_Check(commit)) {
        PyErr_SetString(PyExc_TypeError, "commit: expected a callable");
        return -1;
    }
    KernelObject *k = (KernelObject *)kernel;
    CausalFitObject *p = (CausalFitObject *)positions, *v = (CausalFitObject *)velocities;
    if (require_init(k->ready, "Kernel") < 0 || require_init(p->ready, "CausalFit") < 0 ||
        require_init(v->ready, "CausalFit") < 0)
        return -1;
    if (p->dof != k->dof || v->dof != k->dof) {
        PyErr_SetString(PyExc_ValueError, "the fits and the kernel differ in dof");
        return -1;
    }
    long long gap;
    if (positive_ns(reset_gap, &gap, "reset_gap_ns") < 0)
        return -1;
    if (take_statuses(statuses, self->statuses, FAST_STATUSES, "statuses") < 0)
        return -1;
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
    Py_buffer view;
    if (PyObject_GetBuffer(buffer, &view, PyBUF_C_CONTIGUOUS | PyBUF_WRITABLE) < 0)
        return -1;
    const Py_ssize_t source_size = k->size + 2 * k->dof;
    for (Py_ssize_t i = 0; i < self->slot_count; i++)
        if (self->slots[i] < 0 || 8 * (self->slots[i] + 1) > view.len ||
            self->sources[i] < 0 || self->sources[i] >= source_size) {
            PyErr_Format(PyExc_ValueError, "slot %zd or its source out of range", i);
            PyBuffer_Release(&view);
            return -1;
        }
    for (Py_ssize_t i = 0; i < self->finite_count; i++)
        if (self->finite[i] < 0 || self->finite[i] >= k->size) {
            PyErr_Format(PyExc_ValueError, "finite index %zd out of range", i);
            PyBuffer_Release(&view);
            return -1;
        }
    for (Py_ssize_t i = 0; i < self->stamp_count; i++)
        if (self->stamps[i] < 0 || self->stamps[i] + 8 > view.len) {
            PyErr_Format(PyExc_ValueError, "stamp offset %zd out of range", i);
            PyBuffer_Release(&view);
            return -1;
        }
    self->buffer_view = view; /* held until dealloc: the bytes cannot move meanwhile */
    self->buffer = view.buf, self->buffer_size = view.len;
    Py_INCREF(kernel), Py_INCREF(positions), Py_INCREF(velocities);
    Py_XSETREF(self->commit, Py_NewRef(commit));
    Py_XSETREF(self->kernel, k);
    Py_XSETREF(self->positions, p);
    Py_XSETREF(self->velocities, v);
    self->n = k->dof;
    self->max_position = max_position, self->max_velocity = max_velocity;
    self->max_effort = max_effort, self->reset_gap = gap;
    FastPath_disarm(self);
    self->ready = 1;
    return 0;
}

/* arm(size, key, key_slices, position_offset, velocity_offset, effort_offset, velocity_count,
 *     effort_count, rows, mask, q, qd, measured, time, origin, last_time)
 * rows: the message index of each configured joint (int64 bytes, n); mask: measured-velocity
 * flags (n bytes); q, qd (float64), measured (bool), time (int64): the stream's merged arrays,
 * held (Py_buffer) until disarm. */
static PyObject *FastPath_arm(FastPathObject *self, PyObject *args)
{
    Py_ssize_t size, position_offset, velocity_offset, effort_offset, velocity_count,
        effort_count;
    PyObject *key, *slices, *rows, *mask, *arrays[MERGED_ARRAYS];
    long long origin, last_time;
    if (require_init(self->ready, "StreamFastPath") < 0)
        return NULL;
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
    Py_ssize_t width = 0;
    for (int k = 0; k < n; k++) {
        if (self->rows[k] < 0) {
            PyErr_Format(PyExc_ValueError, "rows: joint %d has the message index %zd (< 0)", k,
                         self->rows[k]);
            return NULL;
        }
        width = self->rows[k] + 1 > width ? self->rows[k] + 1 : width;
    }
    Py_ssize_t counts[3] = {n, velocity_count, effort_count};
    Py_ssize_t offsets[3] = {position_offset, velocity_offset, effort_offset};
    for (int f = 0; f < 3; f++)
        if (counts[f] && (offsets[f] < 0 || offsets[f] + 8 * width > size)) {
            PyErr_SetString(PyExc_ValueError, "value offsets out of range");
            return NULL;
        }
    static const Py_ssize_t itemsizes[MERGED_ARRAYS] = {8, 8, 1, 8};
    for (int k = 0; k < MERGED_ARRAYS; k++) {
        Py_buffer *view = &self->merged[k];
        if (PyObject_GetBuffer(arrays[k], view, PyBUF_C_CONTIGUOUS | PyBUF_WRITABLE) < 0) {
            FastPath_disarm(self);
            return NULL;
        }
        self->merged_held = k + 1;
        if (view->len != n * itemsizes[k] || view->itemsize != itemsizes[k]) {
            PyErr_Format(PyExc_ValueError, "merged array %d: expected %d items of %zd bytes", k,
                         n, itemsizes[k]);
            FastPath_disarm(self);
            return NULL;
        }
    }
    memcpy(self->mask, PyBytes_AS_STRING(mask), (size_t)n);
    self->any_measured = self->any_estimated = 0;
    for (int k = 0; k < n; k++) {
        self->any_measured |= self->mask[k] != 0;
        self->any_estimated |= self->mask[k] == 0;
    }
    self->key = Py_NewRef(key);
    self->q = self->merged[MERGED_Q].buf, self->qd = self->merged[MERGED_QD].buf;
    self->time = self->merged[MERGED_TIME].buf;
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

static inline double read_double(const char *at)
{
    double value;
    memcpy(&value, at, 8);
    return value;
}

#define RETURN_STATUS(status) return Py_NewRef(self->statuses[status])

/* The stream counts a message taken at `time` (ns), received at `receive_time` (a Python int);
 * -1 with the exception set when commit raised. */
static int commit_taken(FastPathObject *self, long long time, PyObject *receive_time,
                        int estimate_finite)
{
    self->taken++;
    PyObject *stamp = PyLong_FromLongLong(time);
    if (stamp == NULL)
        return -1;
    PyObject *argv[3] = {stamp, receive_time, estimate_finite ? Py_True : Py_False};
    PyObject *result = PyObject_Vectorcall(self->commit, argv, 3, NULL);
    Py_DECREF(stamp);
    if (result == NULL)
        return -1;
    Py_DECREF(result);
    return 0;
}


/* ---- the momentum observer in the same call ------------------------------------------------
 *
 * attach_observer(observer, commit, last_fit, friction_sum, friction_count, constants)
 * observer: the compiled MomentumObserver the Python path feeds too (its state is the one
 * state: this path steps it in place); commit: ExternalLoads.commit_compiled(condition,
 * damping, noise_gain), called for each sample the observer took here; last_fit (WRENCH_OUT_SIZE(n) + n
 * float64: the fit's output, then the residual it fitted), friction_sum, friction_count (n
 * float64 each): ExternalLoads' arrays, written in place and held until detach; constants
 * (float64 bytes, MISFIT_CONSTANTS). The observer's drive model (set_drive) turns the efforts
 * into its torque, and its armature (the one of its momentum) is the I_a of the drive effort. */
static PyObject *FastPath_attach_observer(FastPathObject *self, PyObject *args)
{
    PyObject *observer, *commit, *arrays[OBSERVER_ARRAYS], *constants;
    if (require_init(self->ready, "StreamFastPath") < 0)
        return NULL;
    if (!PyArg_ParseTuple(args, "O!OOOOS", &ObserverType, &observer, &commit, &arrays[0],
                          &arrays[1], &arrays[2], &constants))
        return NULL;
    ObserverObject *o = (ObserverObject *)observer;
    const int n = self->n;
    if (require_init(o->ready, "MomentumObserver") < 0)
        return NULL;
    if (o->n != n || !PyCallable_Check(commit)) {
        PyErr_SetString(PyExc_ValueError, "attach_observer: an observer of the kernel's joints "
                                          "and a callable commit");
        return NULL;
    }
    if (PyBytes_GET_SIZE(constants) != 8 * MISFIT_CONSTANTS) {
        PyErr_SetString(PyExc_ValueError, "attach_observer: constants (8) as float64 bytes");
        return NULL;
    }
    FastPath_detach(self);
    const int w_p = self->positions->window, w_v = self->velocities->window;
    const size_t doubles = (size_t)(5 * n + OBSERVED_ROW(n) + WRENCH_OUT_SIZE(n) + 3 * n +
                                    (w_p + w_p * n) + (w_v + w_v * n) + 4 * n + 2 * n);
    self->observer_work = PyMem_Calloc(doubles, sizeof(double));
    if (self->observer_work == NULL)
        return PyErr_NoMemory();
    static const Py_ssize_t sizes[OBSERVER_ARRAYS] = {-1, 1, 1};
    for (int k = 0; k < OBSERVER_ARRAYS; k++) {
        const Py_ssize_t count = k == HELD_FIT ? WRENCH_OUT_SIZE(n) + n : sizes[k] * n;
        static const char *names[] = {"last_fit", "friction_sum", "friction_count"};
        if (get_doubles(arrays[k], &self->held[k], 1, count, names[k]) < 0) {
            FastPath_detach(self);
            return NULL;
        }
        self->held_count = k + 1;
    }
    memcpy(self->observer_work, o->armature, (size_t)n * sizeof(double)); /* w.armature */
    memcpy(self->constants, PyBytes_AS_STRING(constants), sizeof(self->constants));
    self->observer = (ObserverObject *)Py_NewRef(observer);
    self->observed = Py_NewRef(commit);
    Py_RETURN_NONE;
}

/* add_observer_output(buffer, items, sources, flags, flag_sources, stamps): one estimate's
 * serialized messages (int64 bytes each; see ExtraOutput), held until detach */
static PyObject *FastPath_add_observer_output(FastPathObject *self, PyObject *args)
{
    PyObject *buffer, *items, *sources, *flags, *flag_sources, *stamps;
    if (require_init(self->ready, "StreamFastPath") < 0)
        return NULL;
    if (!PyArg_ParseTuple(args, "OSSSSS", &buffer, &items, &sources, &flags, &flag_sources,
                          &stamps))
        return NULL;
    if (self->observer == NULL || self->extra_count >= EXTRA_OUTPUTS) {
        PyErr_SetString(PyExc_ValueError, "add_observer_output: attach_observer first, "
                                          "at most 2 outputs");
        return NULL;
    }
    const int n = self->n;
    ExtraOutput *out = &self->extra[self->extra_count];
    const Py_ssize_t total = (PyBytes_GET_SIZE(items) + PyBytes_GET_SIZE(sources) +
                              PyBytes_GET_SIZE(flags) + PyBytes_GET_SIZE(flag_sources) +
                              PyBytes_GET_SIZE(stamps)) / 8 + 1;
    out->memory = PyMem_Calloc((size_t)total, sizeof(Py_ssize_t));
    if (out->memory == NULL)
        return PyErr_NoMemory();
    Py_ssize_t *at = out->memory;
    int ok = 1;
    out->items = at;
    ok = ok && (out->count = int64s(items, at, total, "items")) >= 0;
    at += ok ? out->count : 0;
    out->sources = at;
    ok = ok && int64s(sources, at, total, "sources") == out->count;
    at += ok ? out->count : 0;
    out->flags = at;
    ok = ok && (out->flag_count = int64s(flags, at, total, "flags")) >= 0;
    at += ok ? out->flag_count : 0;
    out->flag_sources = at;
    ok = ok && int64s(flag_sources, at, total, "flag_sources") == out->flag_count;
    at += ok ? out->flag_count : 0;
    out->stamps = at;
    ok = ok && (out->stamp_count = int64s(stamps, at, total, "stamps")) >= 0;
    if (ok && PyObject_GetBuffer(buffer, &out->view, PyBUF_C_CONTIGUOUS | PyBUF_WRITABLE) < 0)
        ok = 0;
    else if (ok) {
        const Py_ssize_t len = out->view.len;
        for (Py_ssize_t i = 0; ok && i < out->count; i++)
            ok = out->items[i] >= 0 && 8 * (out->items[i] + 1) <= len &&
                 out->sources[i] >= 0 && out->sources[i] < OBSERVED_ROW(n);
        for (Py_ssize_t i = 0; ok && i < out->flag_count; i++)
            ok = out->flags[i] >= 0 && out->flags[i] < len && out->flag_sources[i] >= 0 &&
                 out->flag_sources[i] < OBSERVED_FLAGS(n);
        for (Py_ssize_t i = 0; ok && i < out->stamp_count; i++)
            ok = out->stamps[i] >= 0 && out->stamps[i] + 8 <= len;
        if (!ok) {
            PyBuffer_Release(&out->view);
            PyErr_SetString(PyExc_ValueError, "add_observer_output: a slot out of range");
        }
    }
    if (!ok) {
        if (!PyErr_Occurred())
            PyErr_SetString(PyExc_ValueError, "add_observer_output: one source per slot");
        PyMem_Free(out->memory);
        out->memory = NULL;
        return NULL;
    }
    self->extra_count++;
    Py_RETURN_NONE;
}

static PyObject *FastPath_detach_observer(FastPathObject *self, PyObject *unused)
{
    (void)unused;
    FastPath_detach(self);
    Py_RETURN_NONE;
}

/* Where the observer's part keeps its numbers (observer_work, laid out by attach_observer) */
typedef struct {
    double *armature, *effort, *tau, *drive, *friction, *row, *fit;
    double *merged_q, *merged_qd, *merged_time;
    double *positions_t, *positions_x, *velocities_t, *velocities_x;
    double *start, *integral, *last_known, *residual;
    unsigned char *running;
    Py_ssize_t positions_count, velocities_count;
    long long last_time;
} ObservedWork;

static ObservedWork observed_work(const FastPathObject *self)
{
    const int n = self->n, w_p = self->positions->window, w_v = self->velocities->window;
    ObservedWork w;
    double *at = self->observer_work;
    w.armature = at, w.effort = at + n, w.tau = at + 2 * n, w.drive = at + 3 * n;
    w.friction = at + 4 * n;
    at += 5 * n;
    w.row = at, at += OBSERVED_ROW(n);
    w.fit = at, at += WRENCH_OUT_SIZE(n);
    w.merged_q = at, w.merged_qd = at + n, w.merged_time = at + 2 * n, at += 3 * n;
    w.positions_t = at, w.positions_x = at + w_p, at += w_p + w_p * n;
    w.velocities_t = at, w.velocities_x = at + w_v, at += w_v + w_v * n;
    w.start = at, w.integral = at + n, w.last_known = at + 2 * n, w.residual = at + 3 * n;
    at += 4 * n;
    w.running = (unsigned char *)at; /* 2 n bytes of room: n used */
    w.positions_count = w.velocities_count = 0;
    w.last_time = 0;
    return w;
}

static void save_fit(const CausalFitObject *fit, double *t, double *x, Py_ssize_t *count)
{
    memcpy(t, fit->t, (size_t)fit->window * sizeof(double));
    memcpy(x, fit->x, (size_t)fit->window * fit->dof * sizeof(double));
    *count = fit->count;
}

static void restore_fit(CausalFitObject *fit, const double *t, const double *x,
                        Py_ssize_t count)
{
    memcpy(fit->t, t, (size_t)fit->window * sizeof(double));
    memcpy(fit->x, x, (size_t)fit->window * fit->dof * sizeof(double));
    fit->count = count;
}

/* The stream's merged arrays and fits before this message (so a decline changes nothing) */
static void save_stream(const FastPathObject *self, ObservedWork *w)
{
    const size_t bytes = (size_t)self->n * sizeof(double);
    memcpy(w->merged_q, self->q, bytes);
    memcpy(w->merged_qd, self->qd, bytes);
    memcpy(w->merged_time, self->time, bytes);
    w->last_time = self->last_time;
    save_fit(self->positions, w->positions_t, w->positions_x, &w->positions_count);
    save_fit(self->velocities, w->velocities_t, w->velocities_x, &w->velocities_count);
}

static void restore_stream(FastPathObject *self, const ObservedWork *w)
{
    const size_t bytes = (size_t)self->n * sizeof(double);
    memcpy(self->q, w->merged_q, bytes);
    memcpy(self->qd, w->merged_qd, bytes);
    memcpy(self->time, w->merged_time, bytes);
    self->last_time = w->last_time;
    restore_fit(self->positions, w->positions_t, w->positions_x, w->positions_count);
    restore_fit(self->velocities, w->velocities_t, w->velocities_x, w->velocities_count);
}

/* The observer's integral before its step (every joint started, no restart: the prechecks) */
static void save_observer(const ObserverObject *o, ObservedWork *w)
{
    const size_t bytes = (size_t)o->n * sizeof(double);
    memcpy(w->start, o->start, bytes);
    memcpy(w->integral, o->integral, bytes);
    memcpy(w->last_known, o->last_known, bytes);
    memcpy(w->residual, o->residual, bytes);
    memcpy(w->running, o->running, (size_t)o->n);
}

static void restore_observer(ObserverObject *o, const ObservedWork *w, long long last_stamp)
{
    const size_t bytes = (size_t)o->n * sizeof(double);
    memcpy(o->start, w->start, bytes);
    memcpy(o->integral, w->integral, bytes);
    memcpy(o->last_known, w->last_known, bytes);
    memcpy(o->residual, w->residual, bytes);
    memcpy(o->running, w->running, (size_t)o->n);
    o->last_stamp = last_stamp;
}

/* Whether the observer can take a sample at `time` here: thresholds set (not calibrating),
 * its integral running on every joint, and no restart due (first sample, reset, stamp
 * backwards, gap). Changes nothing. */
static int observer_steady(const ObserverObject *o, long long time)
{
    if (!o->thresholds_set || !o->has_last || time < o->last_stamp ||
        time - o->last_stamp > o->reset_gap)
        return 0;
    for (int j = 0; j < o->n; j++)
        if (!o->started[j])
            return 0;
    return 1;
}

/* effort_misfit of external_loads.py for one sample: whether the efforts do not fit the model
 * (every effort exactly zero while the model needs some; at rest, a torque out of scale) */
static int effort_misfit(const FastPathObject *self, const double *effort, const double *tau,
                         const double *drive, const double *qd)
{
    const int n = self->n;
    const double *c = self->constants, *coulomb = self->observer->coulomb;
    int all_zero = 1, needed = 0, rest = 1, bad = 0;
    for (int j = 0; j < n; j++) {
        all_zero = all_zero && effort[j] == 0.0;
        needed = needed || fabs(drive[j]) > c[ZERO_MODEL_EFFORT];
        rest = rest && fabs(qd[j]) < c[REST_SPEED];
    }
    if (all_zero && needed)
        return 1;
    for (int j = 0; rest && j < n; j++) {
        if (!(fabs(drive[j]) > c[SCALE_MIN_TORQUE]))
            continue;
        const double ratio = tau[j] / drive[j];
        const int in_band = ratio >= 1.0 / c[SCALE_BAND] && ratio <= c[SCALE_BAND];
        bad = bad || (!in_band && fabs(tau[j] - drive[j]) > coulomb[j] +
                                      c[STATIC_RESIDUAL_FLOOR]);
    }
    return bad;
}

static void write_extra(const ExtraOutput *out, const double *row, const unsigned char *flags,
                        const uint32_t stamp[2])
{
    unsigned char *buffer = out->view.buf;
    for (Py_ssize_t i = 0; i < out->count; i++)
        memcpy(buffer + 8 * out->items[i], row + out->sources[i], 8);
    for (Py_ssize_t i = 0; i < out->flag_count; i++)
        buffer[out->flags[i]] = flags[out->flag_sources[i]] ? 1 : 0;
    for (Py_ssize_t i = 0; i < out->stamp_count; i++)
        memcpy(buffer + out->stamps[i], stamp, 8);
}

/* The observer's part of one accepted sample (q, qd, qdd estimated, `outputs` the kernel's):
 * the drive model, the misfit rules, the observer's step, the wrench fit, the contact
 * hysteresis, the friction hint and the estimate's bytes. 0 when the sample is not the common
 * case: then the observer is as it was (the caller restores the stream). */
static int observe_sample(FastPathObject *self, ObservedWork *w, long long time,
                          const double *q, const double *qd, const double *qdd,
                          const double *outputs)
{
    ObserverObject *o = self->observer;
    const int n = self->n;
    if (!observer_prepare(o, q, qd, w->effort, 1, w->tau))
        return 0;
    const double *tau_rb = outputs + LAYOUT_AT(effort, n);
    for (int j = 0; j < n; j++) {
        if (!isfinite(o->known[j]))
            return 0; /* a stopped joint: the Python path's */
        w->friction[j] = o->coulomb[j] * tanh(qd[j] / o->smoothing[j]) + o->viscous[j] * qd[j];
        /* DriveModel.drive_effort: tau_rb + f(qd) + I_a qdd + tau_0, numpy's order */
        w->drive[j] = ((tau_rb[j] + w->friction[j]) + w->armature[j] * qdd[j]) + o->offset[j];
        if (!isfinite(w->drive[j]) || !isfinite(w->tau[j]))
            return 0;
    }
    if (effort_misfit(self, w->effort, w->tau, w->drive, qd))
        return 0; /* counted and named by the Python path */
    const long long last_stamp = o->last_stamp;
    save_observer(o, w);
    observer_advance(o, time);
    double *row = w->row, *fitted = row + 6 + 2 * n;
    int fine = 1;
    for (int j = 0; j < n; j++) {
        fine = fine && o->running[j] && isfinite(o->residual[j]);
        fitted[j] = -o->residual[j]; /* the residual tau_meas - tau_model = -tau_ext */
    }
    if (fine) {
        wrench_fit(o->kernel, fitted, self->constants[SINGULAR_THRESHOLD],
                   self->constants[MAX_DAMPING], w->fit);
        for (int k = 0; k < 6 + n; k++)
            fine = fine && isfinite(w->fit[k]);
    }
    if (!fine) {
        restore_observer(o, w, last_stamp);
        return 0;
    }
    observer_detect(o);
    unsigned char flags[1 + MAX_JOINTS];
    flags[0] = 0;
    for (int j = 0; j < n; j++) {
        flags[1 + j] = o->on[j];
        flags[0] |= o->on[j];
    }
    double *sum = self->held[HELD_FRICTION_SUM].buf, *count = self->held[HELD_FRICTION_COUNT].buf;
    for (int j = 0; j < n; j++) /* the friction hint: r_j sign(qd_j) in motion */
        if (fabs(qd[j]) > self->constants[FRICTION_HINT_SPEED]) {
            sum[j] += (w->tau[j] - w->drive[j]) * (qd[j] > 0.0 ? 1.0 : -1.0);
            count[j] += 1.0;
        }
    memcpy(row, w->fit, 6 * sizeof(double));
    memcpy(row + 6, q, (size_t)n * sizeof(double));
    memcpy(row + 6 + n, qd, (size_t)n * sizeof(double));
    memcpy(row + 6 + 3 * n, w->drive, (size_t)n * sizeof(double));
    memcpy(row + 6 + 4 * n, o->residual, (size_t)n * sizeof(double));
    const uint32_t stamp[2] = {(uint32_t)(time / 1000000000LL), (uint32_t)(time % 1000000000LL)};
    for (int k = 0; k < self->extra_count; k++)
        write_extra(&self->extra[k], row, flags, stamp);
    double *last_fit = self->held[HELD_FIT].buf;
    memcpy(last_fit, w->fit, (size_t)WRENCH_OUT_SIZE(n) * sizeof(double));
    memcpy(last_fit + WRENCH_OUT_SIZE(n), fitted, (size_t)n * sizeof(double));
    return 1;
}

/* ExternalLoads.commit_compiled(condition, damping, noise_gain) of the fit just made (the noise
 * gain max_k s_k / (s_k^2 + lambda^2) over the min(n, 6) kept, as kernel.wrench_estimate); -1
 * when it raised */
static int commit_observed(FastPathObject *self)
{
    const int n = self->n, kept = n < 6 ? n : 6;
    const double *fit = self->held[HELD_FIT].buf, *singular = fit + 6 + n;
    const double *tail = fit + WRENCH_OUT_SIZE(n) - 2;
    double gain = -INFINITY;
    for (int k = 0; k < kept; k++) {
        const double denominator = singular[k] * singular[k] + tail[1];
        const double g = singular[k] / (denominator > 0.0 ? denominator : 1.0);
        gain = g > gain ? g : gain;
    }
    PyObject *condition = PyFloat_FromDouble(tail[0]), *damping = PyFloat_FromDouble(tail[1]);
    PyObject *noise_gain = PyFloat_FromDouble(gain);
    PyObject *result = NULL;
    if (condition != NULL && damping != NULL && noise_gain != NULL) {
        PyObject *argv[3] = {condition, damping, noise_gain};
        result = PyObject_Vectorcall(self->observed, argv, 3, NULL);
    }
    Py_XDECREF(condition);
    Py_XDECREF(damping);
    Py_XDECREF(noise_gain);
    if (result == NULL)
        return -1;
    Py_DECREF(result);
    return 0;
}

/* push(raw: bytes, receive_time: int) -> one of the statuses (see the comment at the top) */
static PyObject *FastPath_push(FastPathObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs != 2 || !PyBytes_CheckExact(args[0]) || !PyLong_CheckExact(args[1])) {
        PyErr_SetString(PyExc_TypeError, "push(raw: bytes, receive_time: int)");
        return NULL;
    }
    if (require_init(self->ready, "StreamFastPath") < 0)
        return NULL;
    if (!self->armed || PyBytes_GET_SIZE(args[0]) != self->size)
        RETURN_STATUS(FAST_DECLINED);
    const char *raw = PyBytes_AS_STRING(args[0]);
    const char *key = PyBytes_AS_STRING(self->key);
    for (Py_ssize_t k = 0; k < self->key_count; k++) {
        Py_ssize_t a = self->keys[2 * k], b = self->keys[2 * k + 1];
        if (memcmp(raw + a, key, (size_t)(b - a)) != 0)
            RETURN_STATUS(FAST_DECLINED);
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
        RETURN_STATUS(FAST_DECLINED);
    const int n = self->n;
    double *source = self->work, *estimates = source + self->kernel->size + 2 * n;
    double *q = estimates + 4 * n, *qd = q + n, *qdd = qd + n;
    const char *positions = raw + self->position_offset;
    for (int c = 0; c < n; c++) {
        q[c] = read_double(positions + 8 * self->rows[c]);
        if (!(fabs(q[c]) <= self->max_position)) /* NaN and inf fail too */
            RETURN_STATUS(FAST_DECLINED);
    }
    const char *velocities = raw + self->velocity_offset;
    for (int c = 0; c < n; c++) {
        double value = self->velocity_count ? read_double(velocities + 8 * self->rows[c]) : NAN;
        int measured = !isnan(value);
        if (measured != (self->mask[c] != 0) || (measured && !(fabs(value) <= self->max_velocity)))
            RETURN_STATUS(FAST_DECLINED);
        qd[c] = measured ? value : self->qd[c];
    }
    ObservedWork work;
    if (self->observer != NULL) /* efforts for every joint, the observer steady */
        work = observed_work(self);
    if (self->observer != NULL && (!self->effort_count || !observer_steady(self->observer, time)))
        RETURN_STATUS(FAST_DECLINED);
    if (self->effort_count) {
        const char *efforts = raw + self->effort_offset;
        for (int c = 0; c < n; c++) {
            double value = read_double(efforts + 8 * self->rows[c]);
            if (!isnan(value) && !(fabs(value) <= self->max_effort))
                RETURN_STATUS(FAST_DECLINED);
            if (self->observer != NULL) {
                if (isnan(value))
                    RETURN_STATUS(FAST_DECLINED);
                work.effort[c] = value;
            }
        }
    }
    /* seconds from the estimators' origin, as (time - origin) / NS_PER_S: both exact doubles */
    const double t = (double)(time - self->origin) / 1e9;
    if ((self->any_measured && !fit_prepare(self->velocities, t)) ||
        (self->any_estimated && !fit_prepare(self->positions, t)))
        RETURN_STATUS(FAST_DECLINED);
    /* accepted: merge (every configured joint is in the message), then the fits in use */
    if (self->observer != NULL)
        save_stream(self, &work);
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
        /* joint_stream.py tests the sum of qd and qdd; with |values| bounded (limits, stamps
         * >= 2 ns apart) no sum of finite ones overflows, so this is the same test */
        finite = finite && isfinite(qd[c]) && isfinite(qdd[c]);
    }
    if (!finite) { /* the stream resets its estimators: nothing to take until the next arm */
        FastPath_disarm(self);
        if (commit_taken(self, time, args[1], 0) < 0)
            return NULL;
        RETURN_STATUS(FAST_ESTIMATE_NON_FINITE);
    }
    const Py_ssize_t size = self->kernel->size;
    kernel_compute_one(self->kernel, q, qd, qdd, source);
    memcpy(source + size, q, n * sizeof(double));
    memcpy(source + size + n, qd, n * sizeof(double));
    int outputs_finite = 1;
    for (Py_ssize_t i = 0; i < self->finite_count && outputs_finite; i++)
        outputs_finite = isfinite(source[self->finite[i]]);
    if (self->observer != NULL &&
        (!outputs_finite || !observe_sample(self, &work, time, q, qd, qdd, source))) {
        restore_stream(self, &work); /* not the common case: the Python path's */
        RETURN_STATUS(FAST_DECLINED);
    }
    if (outputs_finite) {
        for (Py_ssize_t i = 0; i < self->slot_count; i++)
            memcpy(self->buffer + 8 * self->slots[i], source + self->sources[i], 8);
        const uint32_t stamp[2] = {(uint32_t)(time / 1000000000LL),
                                   (uint32_t)(time % 1000000000LL)};
        for (Py_ssize_t i = 0; i < self->stamp_count; i++)
            memcpy(self->buffer + self->stamps[i], stamp, 8);
    }
    if (commit_taken(self, time, args[1], 1) < 0)
        return NULL;
    if (self->observer != NULL && commit_observed(self) < 0)
        return NULL;
    RETURN_STATUS(outputs_finite ? FAST_PUBLISH : FAST_OUTPUT_NON_FINITE);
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

static PyObject *FastPath_get_taken(FastPathObject *self, void *closure)
{
    (void)closure;
    return PyLong_FromSsize_t(self->taken);
}

static PyObject *FastPath_get_observing(FastPathObject *self, void *closure)
{
    (void)closure;
    return PyBool_FromLong(self->observer != NULL);
}

static PyMethodDef FastPath_methods[] = {
    {"push", (PyCFunction)(void (*)(void))FastPath_push, METH_FASTCALL,
     "push(raw, receive_time) -> declined, published into the buffer, estimate not finite, or "
     "outputs not finite (the statuses given to __init__)"},
    {"arm", (PyCFunction)FastPath_arm, METH_VARARGS, "arm(...): the stream's steady state"},
    {"disarm", (PyCFunction)FastPath_disarm_method, METH_NOARGS, "decline every push"},
    {"attach_observer", (PyCFunction)FastPath_attach_observer, METH_VARARGS,
     "attach_observer(observer, commit, last_fit, friction_sum, friction_count, constants): "
     "the momentum observer in the same call"},
    {"add_observer_output", (PyCFunction)FastPath_add_observer_output, METH_VARARGS,
     "add_observer_output(buffer, items, sources, flags, flag_sources, stamps)"},
    {"detach_observer", (PyCFunction)FastPath_detach_observer, METH_NOARGS,
     "the observer's inputs go the Python way again"},
    {NULL, NULL, 0, NULL},
};

static PyGetSetDef FastPath_getset[] = {
    {"armed", (getter)FastPath_get_armed, NULL, "whether push can take a message", NULL},
    {"last_time", (getter)FastPath_get_last_time, NULL, "ns, time of the newest taken", NULL},
    {"taken", (getter)FastPath_get_taken, NULL, "messages taken (any status but declined)", NULL},
    {"observing", (getter)FastPath_get_observing, NULL, "whether the observer is attached", NULL},
    {NULL, NULL, NULL, NULL, NULL},
};

PyTypeObject FastPathType = {
    PyVarObject_HEAD_INIT(NULL, 0)
    .tp_name = "manip_kinematics.compiled._kernel.StreamFastPath",
    .tp_basicsize = sizeof(FastPathObject),
    .tp_dealloc = (destructor)FastPath_dealloc,
    .tp_flags = Py_TPFLAGS_DEFAULT,
    .tp_doc = "One common JointState through the stream, the kernel and the output bytes.",
    .tp_methods = FastPath_methods,
    .tp_getset = FastPath_getset,
    .tp_init = (initproc)FastPath_init,
    .tp_new = PyType_GenericNew,
};
