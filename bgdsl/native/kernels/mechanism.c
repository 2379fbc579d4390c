/* C twins of bgdsl.library.mechanism (packers: bgdsl/native/pack_mechanism.py).
 *
 * Every kernel evaluates rows of the periodic cubic Hermite tables of one geometry (the Python
 * side's _Bank / _Periodic, packed unchanged). Block layout:
 *   p[0] n (points per revolution)   p[1] h = 2π/n (the Python float)   p[2], p[3] kernel-specific
 *   p[4] R (rows), then cell by cell the (value, slope) pair of each row: row r of cell i at
 *   p + 5 + 2·(R·i + r).
 * A NaN or infinite θ gives NaN (Python raises ValueError in int(u); NaN lets the integrator
 * report the non-finite state). */

#define BGMECH_TWO_PI 6.283185307179586476925286766559  /* Python's 2.0 * math.pi */
#define BGMECH_HEAD 5

/* Python's float x % y for y > 0 (CPython float_rem): fmod, moved into [0, y) when negative
 * (can round up to y itself), an exact zero as +0.0. */
BG_INLINE double bgmech_pymod(double x, double y) {
    double mod = fmod(x, y);
    if (mod != 0.0) {
        if ((y < 0) != (mod < 0)) mod += y;
    } else {
        mod = copysign(0.0, y);
    }
    return mod;
}

/* _Bank.at / _Periodic._cell: u = (θ mod 2π)/h, i = min(int(u), n − 1), k = (i + 1) mod n,
 * s = u − i. Returns 0 for a non-finite θ (no cell). */
BG_INLINE int bgmech_cell(const double *p, double theta, int *i, int *k, double *s) {
    int n = (int)p[0];
    double u = bgmech_pymod(theta, BGMECH_TWO_PI) / p[1];
    if (!(u >= 0.0) || !isfinite(u)) return 0;
    int c = (int)u;  /* u ≥ 0: truncation = Python's int() */
    if (c > n - 1) c = n - 1;  /* θ a hair below 2π can round up */
    *i = c;
    *k = (c + 1) % n;
    *s = u - c;
    return 1;
}

/* The Hermite value of row `row` in cell (i, k, s) (_Bank.at's combination, same order):
 * (2s³ − 3s² + 1)y_i + (s³ − 2s² + s)h m_i + (−2s³ + 3s²)y_k + (s³ − s²)h m_k. */
BG_INLINE double bgmech_value(const double *p, int row, int i, int k, double s) {
    const int R = (int)p[4];
    double h = p[1];
    const double *ci = p + BGMECH_HEAD + 2 * (R * i + row), *ck = p + BGMECH_HEAD + 2 * (R * k + row);
    double s2 = s * s, s3 = s * s * s;
    return (2 * s3 - 3 * s2 + 1) * ci[0] + (s3 - 2 * s2 + s) * h * ci[1]
           + (-2 * s3 + 3 * s2) * ck[0] + (s3 - s2) * h * ck[1];
}

/* _Periodic.deriv: the exact derivative of the interpolant of row `row`:
 * (6s² − 6s)y_i/h + (3s² − 4s + 1)m_i + (−6s² + 6s)y_k/h + (3s² − 2s)m_k. */
BG_INLINE double bgmech_deriv(const double *p, int row, int i, int k, double s) {
    const int R = (int)p[4];
    double h = p[1];
    const double *ci = p + BGMECH_HEAD + 2 * (R * i + row), *ck = p + BGMECH_HEAD + 2 * (R * k + row);
    double s2 = s * s;
    return (6 * s2 - 6 * s) * ci[0] / h + (3 * s2 - 4 * s + 1) * ci[1]
           + (-6 * s2 + 6 * s) * ck[0] / h + (3 * s2 - 2 * s) * ck[1];
}

/* make_inertia: J_red(θ) (p[2] = 0) or its interpolant's derivative J′(θ) (p[2] = 1);
 * one row (J, dJ).  a = (theta) */
BG_INLINE double bgk_mech_inertia(const double *p, const double *a) {
    int i, k;
    double s;
    if (!bgmech_cell(p, a[0], &i, &k, &s)) return NAN;
    return p[2] != 0.0 ? bgmech_deriv(p, 0, i, k, s) : bgmech_value(p, 0, i, k, s);
}

/* make_curve: Q_g(θ) or a joint speed ratio r_j(θ); one row (the bank row of the curve).
 * a = (theta) */
BG_INLINE double bgk_mech_curve(const double *p, const double *a) {
    int i, k;
    double s;
    if (!bgmech_cell(p, a[0], &i, &k, &s)) return NAN;
    return bgmech_value(p, 0, i, k, s);
}

/* make_load: p[2] = 1 radial, rows A_x, A_y, B_x, B_y, G_x, G_y:
 *   hypot(A_x θ̈ + B_x ω² + G_x, A_y θ̈ + B_y ω² + G_y);
 * p[2] = 0 axial, p[3] = share, rows A_z, B_z, G_z:  share·|A_z θ̈ + B_z ω·ω + G_z|.
 * a = (theta, omega, alpha) */
BG_INLINE double bgk_mech_load(const double *p, const double *a) {
    int i, k;
    double s;
    const double omega = a[1], alpha = a[2];
    if (!bgmech_cell(p, a[0], &i, &k, &s)) return NAN;
    if (p[2] != 0.0) {
        double w2 = omega * omega;
        double x = bgmech_value(p, 0, i, k, s) * alpha + bgmech_value(p, 2, i, k, s) * w2
                   + bgmech_value(p, 4, i, k, s);
        double y = bgmech_value(p, 1, i, k, s) * alpha + bgmech_value(p, 3, i, k, s) * w2
                   + bgmech_value(p, 5, i, k, s);
        return bg_hypot(x, y);
    }
    return p[3] * fabs(bgmech_value(p, 0, i, k, s) * alpha + bgmech_value(p, 1, i, k, s) * omega * omega
                       + bgmech_value(p, 2, i, k, s));
}
