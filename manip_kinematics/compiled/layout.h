/* The one statement of the output layout: where each output of one sample stands in the flat
 * float64 buffer that Kernel.compute writes, for a chain of n joints.
 *
 * One row per field: its name, its offset (at + at_per_joint n) and its number of values
 * (length + length_per_joint n). Fields follow each other with no gap: the gripper block (40
 * values) first, then the reactions joint-major. The module exports the rows as
 * OUTPUT_FIELDS, and kernel.OutputLayout reads them (from this file when the module is not
 * built), so no other file states an offset.
 *
 *   name                 at  at/joint  len  len/joint   content
 */
#ifndef MANIP_KINEMATICS_LAYOUT_H
#define MANIP_KINEMATICS_LAYOUT_H

#define LAYOUT_FIELDS(X)                                                                       \
    X(pose,                0,  0,       16,  0)    /* T_M, 4x4 row-major */                   \
    X(velocity,           16,  0,        3,  0)    /* v_M, base axes */                       \
    X(acceleration,       19,  0,        3,  0)    /* a_M = d2r_M/dt2, base axes */           \
    X(omega,              22,  0,        3,  0)    /* w of the gripper, base axes */          \
    X(epsilon,            25,  0,        3,  0)    /* e = dw/dt, base axes */                 \
    X(velocity_local,     28,  0,        3,  0)    /* R_M^T v_M */                            \
    X(acceleration_local, 31,  0,        3,  0)    /* R_M^T a_M */                            \
    X(omega_local,        34,  0,        3,  0)    /* R_M^T w */                              \
    X(epsilon_local,      37,  0,        3,  0)    /* R_M^T e */                              \
    X(force,              40,  0,        0,  3)    /* F_i, base axes, (n, 3) */               \
    X(moment,             40,  3,        0,  3)    /* M_i about O_i, base axes */             \
    X(force_local,        40,  6,        0,  3)    /* R_i^T F_i, link i axes */               \
    X(moment_local,       40,  9,        0,  3)    /* R_i^T M_i */                            \
    X(effort,             40, 12,        0,  1)    /* M_i . z_i or F_i . z_i, (n,) */

enum {
#define LAYOUT_CONSTANTS(name, at, at_per_joint, length, length_per_joint)                    \
    LAYOUT_AT_##name = (at), LAYOUT_AT_PER_JOINT_##name = (at_per_joint),                    \
    LAYOUT_LENGTH_##name = (length), LAYOUT_LENGTH_PER_JOINT_##name = (length_per_joint),
    LAYOUT_FIELDS(LAYOUT_CONSTANTS)
#undef LAYOUT_CONSTANTS
};

/* The offset of `field` for n joints. */
#define LAYOUT_AT(field, n) (LAYOUT_AT_##field + LAYOUT_AT_PER_JOINT_##field * (n))

/* Values per sample: the end of the last field. */
#define LAYOUT_SIZE(n)                                                                         \
    (LAYOUT_AT(effort, n) + LAYOUT_LENGTH_effort + LAYOUT_LENGTH_PER_JOINT_effort * (n))

/* The gripper block: the values that do not depend on n. */
#define LAYOUT_GRIPPER_SIZE LAYOUT_AT(force, 0)

#endif
