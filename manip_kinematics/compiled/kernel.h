/* What the C files of manip_kinematics.compiled._kernel share: the object types, the algorithms'
 * entry points and the buffer helpers.
 *
 *   chain.c      the matrix-method recursion and the gripper outputs (kinematics.py)
 *   reactions.c  the d'Alembert backward pass and the efforts (kinetostatics.py)
 *   savgol.c     CausalFit, the causal Savitzky-Golay update (estimation.CausalSavitzkyGolay)
 *   observer.c   MomentumObserver, the momentum observer and contact detector (observer.py)
 *   wrench.c     the external wrench fit on the gripper Jacobian (external.py)
 *   fast_path.c  StreamFastPath, one common JointState from bytes to output bytes
 *   module.c     the Kernel type (chain + reactions for Python), buffer helpers, the module
 *   layout.h     the output offsets, stated once
 *
 * Plain CPython API and the buffer protocol only (no numpy C API), so one build serves every
 * numpy version. The GIL is held throughout a call, so an object's work buffers are never used
 * by two calls at once. Each object is initialised once: __init__ on an initialised object is
 * refused (a fast path holds pointers sized by the first one).
 */
#ifndef MANIP_KINEMATICS_KERNEL_H
#define MANIP_KINEMATICS_KERNEL_H

#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include "layout.h"

/* Bumped whenever the layout or a signature changes: kernel.py refuses a stale build. */
#define KERNEL_ABI 8
/* The most joints a Kernel takes (kernel.make_computer falls back to numpy above it). */
#define MAX_JOINTS 4096

/* ---- Kernel: one robot's model constants and work buffers (module.c, chain.c, reactions.c) - */

typedef struct {
    PyObject_HEAD
    int ready;        /* __init__ succeeded */
    int dof;
    Py_ssize_t size;  /* doubles written per sample: LAYOUT_SIZE(dof) */
    double *memory;   /* one block: the model constants, then the work buffers */
    unsigned char *prismatic;
    /* per joint: O, O Lambda, O Lambda^2 (4x4 each), axis z (3); per link: mass, com c (3),
     * inertia I about the COM (3x3), all in link axes, the payload lumped in */
    double *origin, *origin_l, *origin_l2, *axis, *mass, *com, *inertia;
    double gripper[16], gravity[3];
    double *frames; /* work: per link [T (3x4), Td (3x4), Tdd (3x4)] = 36 doubles, then the
                     * wrench fit's J^T and J^T V (n x 6 each, wrench.c) */
} KernelObject;

/* doubles of KernelObject.memory per joint */
#define KERNEL_DOUBLES_PER_JOINT (16 * 3 + 3 + 1 + 3 + 9 + 36 + 12)

extern PyTypeObject KernelType;

/* chain.c: O Lambda and O Lambda^2 of every joint (origin, axis and prismatic set) */
void chain_prepare(KernelObject *self);
/* chain.c: the link frames and their derivatives into self->frames */
void chain_frames(KernelObject *self, const double *q, const double *qd, const double *qdd);
/* chain.c: the gripper block of the layout from the last link's frames */
void chain_gripper(const KernelObject *self, double *out);
/* reactions.c: the reactions and efforts of the layout from the link frames */
void reactions_backward(const KernelObject *self, double *out);

/* wrench.c: the damped least-squares wrench on the gripper explaining the effort residual r
 * (n), on the link frames of the last chain_frames; out (WRENCH_OUT_SIZE(n) doubles): wrench
 * [F; M] (6, gripper axes), r + J^T W (n), singular values (6, largest first, 0 past min(n, 6)),
 * V^T (6x6, rows by singular value), condition, damping lambda^2 */
void wrench_fit(const KernelObject *self, const double *residual, double singular_threshold,
                double max_damping, double *out);
#define WRENCH_OUT_SIZE(n) (6 + (n) + 6 + 36 + 2)

/* Every output of one sample into out (LAYOUT_SIZE(dof) doubles). */
static inline void kernel_compute_one(KernelObject *self, const double *q, const double *qd,
                                      const double *qdd, double *out)
{
    chain_frames(self, q, qd, qdd);
    chain_gripper(self, out);
    reactions_backward(self, out);
}

/* ---- CausalFit (savgol.c) ------------------------------------------------------------------ */

enum { FIT_WARMING = 0, FIT_ESTIMATED = 1, FIT_WEIGHTS_NEEDED = 2, FIT_STATUSES = 3 };

typedef struct {
    PyObject_HEAD
    int ready;
    int dof, window, order;
    Py_ssize_t count;  /* samples taken since the last reset */
    int weights_valid; /* the cached weights are for cached_offsets */
    PyObject *statuses[FIT_STATUSES]; /* what update returns for each FIT_* */
    double *memory;
    double *t, *x;            /* window stamps (W), samples (W x dof), newest last */
    double *offsets, *cached; /* t - t_newest, and the offsets the weights are for (W each) */
    double *weights;          /* (2 x W): d/dt, d2/dt2 */
    double *vandermonde;      /* (W x (p+1)) */
    double *gram, *lower, *solution; /* (p+1)^2, (p+1)^2, (p+1) x 2 */
} CausalFitObject;

extern PyTypeObject CausalFitType;

/* Whether `fit` takes the newest stamp t (no merge, no reset: t after the window) with
 * non-singular weights; computes and caches those weights as update would, without moving the
 * window. */
int fit_prepare(CausalFitObject *fit, double t);
/* The window moves on by (t, x); the estimates (2 dof) into out (fit_prepare succeeded). */
void fit_commit(CausalFitObject *fit, double t, const double *x, double *out);

/* ---- MomentumObserver (observer.c) -------------------------------------------------------- */

enum { CAUSE_FIRST_SAMPLE = 0, CAUSE_RESET = 1, CAUSE_STAMP_BACKWARDS = 2, CAUSE_GAP = 3,
       CAUSE_NON_FINITE_STATE = 4, CAUSES = 5 };
/* DriveModel.meaning of a joint, as set_drive takes it */
enum { MEANING_TORQUE = 0, MEANING_CURRENT = 1, MEANING_GRAVITY_COMPENSATED = 2,
       MEANING_NONE = 3 };

typedef struct {
    PyObject_HEAD
    int ready;
    int n;
    KernelObject *kernel;
    PyObject *causes[CAUSES]; /* what push returns for each restart cause */
    long long reset_gap;      /* ns */
    double *memory;
    /* per joint: K_O; p_0, s, the last beta; this sample's p, C^T qd, g, beta, tau, r; the
     * detector's high and low; the drive model; I_a (in p = (M + diag(I_a)) qd); zeros (qdd
     * for chain_frames) */
    double *gain, *start, *integral, *last_known;
    double *momentum, *coriolis_transpose, *gravity, *known, *torque, *residual;
    double *high, *low;
    double *scale, *current_offset, *coulomb, *smoothing, *viscous, *offset, *armature;
    double *zeros;
    double *scratch;      /* the joint torques of observer_take */
    unsigned char *flags; /* per joint: started, running, finite, in contact, meaning */
    unsigned char *started, *running, *finite, *on, *meaning;
    long long *stopped;   /* per joint: samples with a non-finite beta_j */
    long long restarts[CAUSES];
    long long last_stamp, contacts;
    int has_last, pending, thresholds_set;
} ObserverObject;

#define OBSERVER_DOUBLES_PER_JOINT 22
#define OBSERVER_FLAGS_PER_JOINT 5

extern PyTypeObject ObserverType;

/* One sample into the observer: tau after the drive model, or (effort) a measured effort the
 * drive model turns into tau; the restart cause (CAUSE_*) or -1; r in residual, running. What a
 * fast path calls (the GIL held, as every call here). */
int observer_take(ObserverObject *self, long long stamp, const double *q, const double *qd,
                  const double *tau, int effort);
/* observer_take in two halves, for a fast path that may still decline between them:
 * observer_prepare computes the terms and beta of one sample into `known` and changes nothing
 * else (0: q or qd not finite, nothing computed); with `effort`, tau is a measured effort that
 * the drive model turns into the observer's torque, its joint torque (before friction and
 * offset) into joint_torque (n). observer_advance then takes the step (as observer_take). */
int observer_prepare(ObserverObject *self, const double *q, const double *qd, const double *tau,
                     int effort, double *joint_torque);
int observer_advance(ObserverObject *self, long long stamp);
/* DriveModel.joint_torque_from_effort (g(q) of the last terms for gravity-compensated joints) */
void observer_effort_torque(const ObserverObject *self, const double *effort, double *tau);
/* ContactDetector.push on the last answer (thresholds_set): the joints in contact in on; 1 at
 * an onset. */
int observer_detect(ObserverObject *self);

/* ---- StreamFastPath (fast_path.c) ---------------------------------------------------------- */

extern PyTypeObject FastPathType;

/* ---- buffers (module.c) -------------------------------------------------------------------- */

/* A C-contiguous float64 buffer of `count` items (count < 0: any count), else an exception
 * naming `name`; on success the caller releases the view. */
int get_doubles(PyObject *obj, Py_buffer *view, int writable, Py_ssize_t count,
                const char *name);
/* The statuses tuple of an object's constructor: `count` objects into out (new references);
 * NULL (the default): the ints 0 .. count - 1. */
int take_statuses(PyObject *statuses, PyObject **out, int count, const char *name);

/* "<Type> is initialised once: make a new one" when `ready`; -1 then. */
int refuse_second_init(int ready, const char *type_name);
/* "<Type> is not initialised" unless `ready`; -1 then. */
int require_init(int ready, const char *type_name);

#endif
