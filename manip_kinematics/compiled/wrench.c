/* The external wrench on the gripper from joint torques (external.estimate_external_wrench, on
 * the gripper Jacobian of external.gripper_jacobian in gripper axes), from the link frames of
 * chain_frames:
 *
 *   column i of J = [z_i x (p_M - p_i); z_i] (revolute) or [z_i; 0] (prismatic), rotated by R_M^T;
 *   J^T = U S V^T (one-sided Jacobi on the 6 columns of J^T: J^T V = B, s_k = |B_k|,
 *                  U_k = B_k / s_k);
 *   lambda^2 = 0 while s_min >= SINGULAR_THRESHOLD, else MAX_DAMPING^2 (1 - (s_min/threshold)^2);
 *   W = -V diag(s_k / (s_k^2 + lambda^2)) U^T r = -sum_k V_k (B_k . r) / (s_k^2 + lambda^2),
 *   unexplained = r + J^T W,
 *
 * over the min(n, 6) largest s_k (the others are the null space of J^T, no component). LAPACK's
 * SVD and this one agree to rounding in W; V may differ by signs and by a rotation within equal
 * singular values.
 */
#include <math.h>
#include <string.h>

#include "kernel.h"
#include "matrix.h"

#define JACOBI_SWEEPS 40

void wrench_fit(const KernelObject *self, const double *residual, double singular_threshold,
                double max_damping, double *out)
{
    const int n = self->dof;
    /* J^T, n x 6 row-major: row i is column i of J in gripper axes */
    double *a = self->frames + 36 * n; /* work: n x 6 after the frames (WRENCH_WORK) */
    const double *tn = self->frames + 36 * (n - 1);
    double pose[12];
    top_times(tn, self->gripper, pose); /* T_M = T_n G, top rows */
    const double p_m[3] = {pose[3], pose[7], pose[11]};
    for (int i = 0; i < n; i++) {
        const double *t = self->frames + 36 * i;
        double z[3], lever[3], z_m[3], lever_m[3];
        rotate(t, self->axis + 3 * i, z); /* z_i = R_i a_i */
        for (int r = 0; r < 3; r++)
            lever[r] = p_m[r] - t[4 * r + 3];
        rotate_back(pose, z, z_m);        /* R_M^T z_i */
        rotate_back(pose, lever, lever_m); /* R_M^T (p_M - p_i) */
        double *row = a + 6 * i;
        if (self->prismatic[i]) {
            row[0] = z_m[0], row[1] = z_m[1], row[2] = z_m[2];
            row[3] = row[4] = row[5] = 0.0;
        } else {
            row[0] = z_m[1] * lever_m[2] - z_m[2] * lever_m[1];
            row[1] = z_m[2] * lever_m[0] - z_m[0] * lever_m[2];
            row[2] = z_m[0] * lever_m[1] - z_m[1] * lever_m[0];
            row[3] = z_m[0], row[4] = z_m[1], row[5] = z_m[2];
        }
    }
    /* one-sided Jacobi: rotate pairs of columns of B = J^T V until they are orthogonal */
    double *b = a + 6 * n; /* n x 6 */
    memcpy(b, a, (size_t)(6 * n) * sizeof(double));
    double v[36] = {0.0};
    for (int k = 0; k < 6; k++)
        v[7 * k] = 1.0;
    for (int sweep = 0; sweep < JACOBI_SWEEPS; sweep++) {
        int rotated = 0;
        for (int p = 0; p < 5; p++)
            for (int q = p + 1; q < 6; q++) {
                double alpha = 0.0, beta = 0.0, gamma = 0.0;
                for (int i = 0; i < n; i++) {
                    const double bp = b[6 * i + p], bq = b[6 * i + q];
                    alpha += bp * bp, beta += bq * bq, gamma += bp * bq;
                }
                if (fabs(gamma) <= 1e-15 * sqrt(alpha * beta) || gamma == 0.0)
                    continue;
                rotated = 1;
                const double zeta = (beta - alpha) / (2.0 * gamma);
                const double t = (zeta >= 0.0 ? 1.0 : -1.0) /
                                 (fabs(zeta) + sqrt(1.0 + zeta * zeta));
                const double c = 1.0 / sqrt(1.0 + t * t), s = c * t;
                for (int i = 0; i < n; i++) {
                    const double bp = b[6 * i + p], bq = b[6 * i + q];
                    b[6 * i + p] = c * bp - s * bq;
                    b[6 * i + q] = s * bp + c * bq;
                }
                for (int i = 0; i < 6; i++) {
                    const double vp = v[6 * i + p], vq = v[6 * i + q];
                    v[6 * i + p] = c * vp - s * vq;
                    v[6 * i + q] = s * vp + c * vq;
                }
            }
        if (!rotated)
            break;
    }
    /* the singular values, largest first */
    double s[6];
    int order[6];
    for (int k = 0; k < 6; k++) {
        double sum = 0.0;
        for (int i = 0; i < n; i++)
            sum += b[6 * i + k] * b[6 * i + k];
        s[k] = sqrt(sum);
        order[k] = k;
    }
    for (int x = 1; x < 6; x++) /* insertion sort by s, descending */
        for (int y = x; y > 0 && s[order[y]] > s[order[y - 1]]; y--) {
            const int swap = order[y];
            order[y] = order[y - 1], order[y - 1] = swap;
        }
    const int rank = n < 6 ? n : 6;
    const double s_max = s[order[0]], s_min = s[order[rank - 1]];
    double shortfall = s_min / singular_threshold;
    shortfall = shortfall < 0.0 ? 0.0 : (shortfall > 1.0 ? 1.0 : shortfall);
    const double damping = s_min >= singular_threshold
                               ? 0.0
                               : max_damping * max_damping * (1.0 - shortfall * shortfall);
    double *wrench = out, *unexplained = out + 6, *singular = out + 6 + n;
    double *vt = singular + 6;
    memset(wrench, 0, 6 * sizeof(double));
    for (int x = 0; x < rank; x++) {
        const int k = order[x];
        const double denominator = s[k] * s[k] + damping;
        if (!(denominator > 0.0))
            continue;
        double projected = 0.0; /* B_k . r = s_k U_k . r */
        for (int i = 0; i < n; i++)
            projected += b[6 * i + k] * residual[i];
        for (int r = 0; r < 6; r++)
            wrench[r] -= v[6 * r + k] * projected / denominator;
    }
    for (int i = 0; i < n; i++) { /* r + J^T W */
        double sum = residual[i];
        for (int r = 0; r < 6; r++)
            sum += a[6 * i + r] * wrench[r];
        unexplained[i] = sum;
    }
    for (int x = 0; x < 6; x++) {
        singular[x] = x < rank ? s[order[x]] : 0.0;
        for (int r = 0; r < 6; r++)
            vt[6 * x + r] = v[6 * r + order[x]]; /* rows of V^T, by singular value */
    }
    double *tail = vt + 36;
    tail[0] = s_min > 0.0 ? s_max / s_min : INFINITY; /* condition */
    tail[1] = damping;
}
