/* The chain: link frames and their derivatives by the matrix method, and the gripper outputs
 * (kinematics.py, the paper's recursion):
 *
 *   T_i = T_{i-1} A_i,  Td_i = Td_{i-1} A_i + T_{i-1} Ad_i,
 *   Tdd_i = Tdd_{i-1} A_i + 2 Td_{i-1} Ad_i + T_{i-1} Add_i,
 *   A = O J(q), Ad = qd A Lambda, Add = qdd A Lambda + qd^2 A Lambda^2,
 *   v_M = Td_n [g; 1],  a_M = Tdd_n [g; 1],
 *   [w]x = skew part of Rd R^T, [e]x = skew part of Rdd R^T.
 */
#include <math.h>
#include <string.h>

#include "kernel.h"
#include "matrix.h"

void chain_prepare(KernelObject *self)
{
    for (int i = 0; i < self->dof; i++) {
        /* Lambda = [[ [z]x, 0 ], [0, 0]] (revolute) or [[0, z], [0, 0]] (prismatic) */
        double generator[16] = {0.0};
        const double *z = self->axis + 3 * i;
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
}

void chain_frames(KernelObject *self, const double *q, const double *qd, const double *qdd)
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

void chain_gripper(const KernelObject *self, double *out)
{
    const double *t = self->frames + 36 * (self->dof - 1), *td = t + 12, *tdd = t + 24;
    const double *g = self->gripper;
    double *pose = out + LAYOUT_AT(pose, 0);
    top_times(t, g, pose); /* T_M = T_n G */
    pose[12] = pose[13] = pose[14] = 0.0;
    pose[15] = 1.0;
    const double point[4] = {g[3], g[7], g[11], 1.0};
    double *v = out + LAYOUT_AT(velocity, 0), *acc = out + LAYOUT_AT(acceleration, 0);
    for (int r = 0; r < 3; r++) {
        double vr = 0.0, ar = 0.0;
        for (int k = 0; k < 4; k++) {
            vr += td[4 * r + k] * point[k];
            ar += tdd[4 * r + k] * point[k];
        }
        v[r] = vr;   /* v_M = Td_n [g; 1] */
        acc[r] = ar; /* a_M = Tdd_n [g; 1] */
    }
    double *omega = out + LAYOUT_AT(omega, 0), *epsilon = out + LAYOUT_AT(epsilon, 0);
    vee_times_transpose(td, t, omega);    /* [w]x = Rd R^T */
    vee_times_transpose(tdd, t, epsilon); /* e = vee(Rdd R^T) */
    /* R_M^T x; the pose is 4x4 row-major, its rotation block read as 3x4 rows: stride 4 */
    rotate_back(pose, v, out + LAYOUT_AT(velocity_local, 0));
    rotate_back(pose, acc, out + LAYOUT_AT(acceleration_local, 0));
    rotate_back(pose, omega, out + LAYOUT_AT(omega_local, 0));
    rotate_back(pose, epsilon, out + LAYOUT_AT(epsilon_local, 0));
}
