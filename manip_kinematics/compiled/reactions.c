/* The reactions: the paper's d'Alembert backward pass, link by link from the gripper to the
 * base, and the efforts (kinetostatics.py; the numpy core sums a pseudo-inertia instead, so the
 * two share no code below the model):
 *
 *   F_i = F_{i+1} + m_i (a_S,i - g),
 *   M_i = M_{i+1} + (O_{i+1} - O_i) x F_{i+1} + (S_i - O_i) x m_i (a_S,i - g)
 *         + I_S,i e_i + w_i x I_S,i w_i,
 *   effort_i = (R_i^T M_i) . z_i (revolute) or (R_i^T F_i) . z_i (prismatic).
 */
#include <string.h>

#include "kernel.h"
#include "matrix.h"

void reactions_backward(const KernelObject *self, double *out)
{
    const int n = self->dof;
    double *force = out + LAYOUT_AT(force, n), *moment = out + LAYOUT_AT(moment, n);
    double *force_local = out + LAYOUT_AT(force_local, n);
    double *moment_local = out + LAYOUT_AT(moment_local, n), *effort = out + LAYOUT_AT(effort, n);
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
