/* Small matrix helpers of the chain and the reactions. Matrices are row-major; a frame's 3x4 top
 * rows are stored (the bottom row of T is e4^T, of its derivatives zero). */
#ifndef MANIP_KINEMATICS_MATRIX_H
#define MANIP_KINEMATICS_MATRIX_H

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

#endif
