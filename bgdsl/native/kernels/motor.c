/* C twins of bgdsl.library.motor (parameter blocks packed by bgdsl/native/pack_motor.py).
 *
 * The loss laws solve the implicit shaft torque T2 + L(w, T2) = T1 exactly as
 * motor.solve_shaft_torque does: same bracket expansion, the same Newton/bisection steps, the same
 * golden-section least-residual fallback, the same constants (LOCAL_MAX_ITER, LOCAL_RTOL and
 * LOCAL_MAX_EXPAND are packed into the block from bgdsl.constants, so they cannot drift apart).
 * Every expression keeps Python's evaluation order, so results agree to the last bit or two.
 * Python's memo of the last call (_loss_law) is a pure cache and has no counterpart here.
 *
 * Block layouts (offsets; "model" is the 9-entry ParametricLosses block
 * [w_N, T_N, mag, tq, fe0, fe1, fw0, fw1, i0], "table" the LossMap block
 * [nw, nt, abs_w, abs_t, w[nw], t[nt], v[nw*nt] row-major by speed]):
 *   parametric_loss     [max_iter, rtol, max_expand, split, eps2, inv_eps2, c0, c2, inv_eps, model]
 *   parametric_residual [cdm, P0, k1, k2, model]
 *   map_loss            [max_iter, rtol, max_expand, inv_eps, table]
 *   map_residual        [inv_eps, cdm, P0, k1, k2, i0, T_N, table]
 */

typedef double (*bg_motor_mech)(const double *p, double w, double torque);

/* Index of the solver constants at the head of the loss blocks. */
#define BG_MOTOR_MAX_ITER 0
#define BG_MOTOR_RTOL 1
#define BG_MOTOR_MAX_EXPAND 2

/* ParametricLosses.__call__: P_loss(|w|, T) of the IE-class model (same sums, same order). */
static BG_UNUSED double bg_motor_ploss(const double *m, double w_abs, double torque) {
    double x = w_abs / m[0], tau = torque / m[1];
    if (x <= 1.0)
        return m[2] + m[3] * tau * tau + m[4] * x + m[5] * x * x + x * (m[6] + m[7] * x * x);
    double phi2 = 1.0 / (x * x);
    return m[2] * phi2 + m[3] * tau * tau / phi2 + m[4] / x + m[5] + x * (m[6] + m[7] * x * x);
}

/* ParametricLosses.current: per-unit stator current sqrt(i0^2 phi^2 + (1 - i0^2) tau^2 / phi^2). */
static BG_UNUSED double bg_motor_current(const double *m, double w_abs, double torque) {
    double x = w_abs / m[0];
    double phi2 = x <= 1.0 ? 1.0 : 1.0 / (x * x);
    double tau = torque / m[1], i0 = m[8];
    return sqrt(i0 * i0 * phi2 + (1.0 - i0 * i0) * tau * tau / phi2);
}

/* LossMap._cell: the cell index and fraction of x on a strictly increasing axis, clamped at the
 * ends (fraction 0 at the first cell, 1 at the last); i = bisect_right(axis, x) - 1 inside.
 * NaN: Python raises IndexError there (bisect runs off the end); the twin returns a NaN fraction
 * in cell 0 instead, so the result is NaN (no out-of-bounds read). */
static BG_UNUSED int bg_motor_cell(const double *axis, int n, double x, double *frac) {
    if (isnan(x)) { *frac = x; return 0; }
    if (x <= axis[0]) { *frac = 0.0; return 0; }
    if (x >= axis[n - 1]) { *frac = 1.0; return n - 2; }
    int lo = 0, hi = n;
    while (lo < hi) {  /* bisect_right */
        int mid = (lo + hi) / 2;
        if (x < axis[mid]) hi = mid; else lo = mid + 1;
    }
    int i = lo - 1;
    *frac = (x - axis[i]) / (axis[i + 1] - axis[i]);
    return i;
}

/* LossMap.__call__: bilinear T_map(w, T); an axis starting at >= 0 is read with |w| (|T|). */
static BG_UNUSED double bg_motor_table(const double *tab, double w, double torque) {
    int nw = (int)tab[0], nt = (int)tab[1];
    const double *ws = tab + 4, *ts = ws + nw, *v = ts + nt;
    double fw, ft;
    int i = bg_motor_cell(ws, nw, tab[2] != 0.0 ? fabs(w) : w, &fw);
    int j = bg_motor_cell(ts, nt, tab[3] != 0.0 ? fabs(torque) : torque, &ft);
    const double *r0 = v + (size_t)i * nt, *r1 = r0 + nt;
    double lo = r0[j] + (r0[j + 1] - r0[j]) * ft;
    double hi = r1[j] + (r1[j + 1] - r1[j]) * ft;
    return lo + (hi - lo) * fw;
}

/* solve_shaft_torque's h(x) = s (x + L(w, x) - t1), non-finite -> +inf. */
static BG_UNUSED double bg_motor_h(bg_motor_mech mech, const double *p, double w, double t1, double s,
                                   double x) {
    double value = s * (x + mech(p, w, x) - t1);
    return isfinite(value) ? value : INFINITY;
}

/* _least_residual: golden section between the neighbours (d_prev, d_next) of the best step d_k
 * (residual f_k) of the bracket search; returns t1 - s d of the least of (f_k, d_k), (fc, c),
 * (fd, d) compared as Python tuples (residual first, then d). */
static BG_UNUSED double bg_motor_least(bg_motor_mech mech, const double *p, double w, double t1, double s,
                                       double f_k, double d_k, double a, double b, int max_iter) {
    const double g = 0.5 * (sqrt(5.0) - 1.0);
    double c = b - g * (b - a), d = a + g * (b - a);
    double fc = bg_motor_h(mech, p, w, t1, s, t1 - s * c), fd = bg_motor_h(mech, p, w, t1, s, t1 - s * d);
    for (int it = 0; it < max_iter; ++it) {
        if (fc < fd) {
            b = d; d = c; fd = fc;
            c = b - g * (b - a);
            fc = bg_motor_h(mech, p, w, t1, s, t1 - s * c);
        } else {
            a = c; c = d; fc = fd;
            d = a + g * (b - a);
            fd = bg_motor_h(mech, p, w, t1, s, t1 - s * d);
        }
    }
    /* min() over tuples keeps the first unless a later one is strictly smaller */
    double bf = f_k, bd = d_k;
    if (fc != bf ? fc < bf : c < bd) { bf = fc; bd = c; }
    if (fd != bf ? fd < bf : d < bd) { bf = fd; bd = d; }
    return t1 - s * bd;
}

/* solve_shaft_torque(t1, w, mech)[0]: T2 with T2 + L(w, T2) = t1 (the converged flag is unused by
 * the laws). The bracket search's steps are d_0 = 0, d_1 = h(t1), d_{i+1} = 2 d_i; instead of the
 * list of steps only the first least residual and its neighbours are kept (all _least_residual uses). */
static BG_UNUSED double bg_motor_solve(bg_motor_mech mech, const double *p, double t1, double w) {
    if (!(isfinite(t1) && isfinite(w))) return t1;
    const int max_iter = (int)p[BG_MOTOR_MAX_ITER], max_expand = (int)p[BG_MOTOR_MAX_EXPAND];
    const double rtol = p[BG_MOTOR_RTOL];
    double s = w >= 0.0 ? 1.0 : -1.0;
    double scale = 1.0 + fabs(t1);
    double hi = t1, f_hi = bg_motor_h(mech, p, w, t1, s, t1);
    if (f_hi <= rtol * scale) return t1;
    /* steps[0] = (0, f_hi): the best so far, no previous, no next yet */
    double best_f = f_hi, best_d = 0.0, prev_d = 0.0, next_d = 0.0, last_d = 0.0;
    int best_k = 0, has_next = 0, n_steps = 1, found = 0;
    double d = f_hi, lo = 0.0, f_lo = 0.0;
    for (int it = 0; it < max_expand; ++it) {
        double x = t1 - s * d;
        double fx = bg_motor_h(mech, p, w, t1, s, x);
        /* steps.append((d, fx)) */
        if (n_steps == best_k + 1) { next_d = d; has_next = 1; }
        if (fx < best_f) { best_f = fx; prev_d = last_d; best_d = d; best_k = n_steps; has_next = 0; }
        last_d = d;
        ++n_steps;
        if (fx <= 0.0) { lo = x; f_lo = fx; found = 1; break; }
        d *= 2.0;
    }
    if (!found) {
        double a = best_k > 0 ? prev_d : 0.0;
        double b = has_next ? next_d : best_d;
        return bg_motor_least(mech, p, w, t1, s, best_f, best_d, a, b, max_iter);
    }
    if (f_lo == 0.0) return lo;
    double a = lo, fa = f_lo, b = hi, fb = f_hi;  /* h(a) < 0 < h(b) */
    double x = a - fa * (b - a) / (fb - fa);
    for (int it = 0; it < max_iter; ++it) {
        double fx = bg_motor_h(mech, p, w, t1, s, x);
        if (fabs(fx) <= rtol * scale) return x;
        if (fx < 0.0) { a = x; fa = fx; } else { b = x; fb = fx; }
        double step = 1e-7 * (fabs(x) + scale);
        double slope = (bg_motor_h(mech, p, w, t1, s, x + step) - fx) / step;
        double xn = slope != 0.0 && isfinite(slope) ? x - fx / slope : NAN;
        if (!(bg_min2(a, b) < xn && xn < bg_max2(a, b))) xn = 0.5 * (a + b);
        x = xn;
        if (fabs(b - a) <= rtol * scale) return x;
    }
    return x;
}

/* _parametric_mech, split "torque": _safe_torque(P_loss(|w|, T), w) = P w / (w^2 + eps^2 exp(-w^2/eps^2)). */
static BG_UNUSED double bg_motor_mech_torque(const double *p, double w, double torque) {
    return bg_motor_ploss(p + 9, fabs(w), torque) * w / (w * w + p[4] * exp(-w * w * p[5]));
}

/* _parametric_mech, split "mechanical": T_fw = (c0 + c2 x^2) tanh(w/eps), x = w/w_N. */
static BG_UNUSED double bg_motor_mech_fw(const double *p, double w, double torque) {
    (void)torque;
    double x = w / p[9];
    return (p[6] + p[7] * x * x) * tanh(w * p[8]);
}

/* map_loss's mech: T_map(w, T) tanh(w/eps). */
static BG_UNUSED double bg_motor_mech_map(const double *p, double w, double torque) {
    return bg_motor_table(p + 4, w, torque) * tanh(w * p[3]);
}

/* motor.parametric_loss: L(w, T1) = T1 - T2(T1, w); a = (w, t1). */
static double bgk_motor_parametric_loss(const double *p, const double *a) {
    double w = a[0], t1 = a[1];
    bg_motor_mech mech = p[3] != 0.0 ? bg_motor_mech_torque : bg_motor_mech_fw;
    return t1 - bg_motor_solve(mech, p, t1, w);
}

/* motor.parametric_residual: max(P_loss(|w|, T2) - L w + P_CDM(i), 0) / u, T2 = t1 - L;
 * a = (u, w, t1, mech_loss). */
static double bgk_motor_parametric_residual(const double *p, const double *a) {
    double u = a[0], w = a[1], t1 = a[2], mech_loss = a[3];
    const double *m = p + 4;
    double t2 = t1 - mech_loss;
    double pw = bg_motor_ploss(m, fabs(w), t2) - mech_loss * w;
    if (p[0] != 0.0) {
        double i = bg_motor_current(m, fabs(w), t2);
        pw += p[1] + (p[2] + p[3] * i) * i;
    }
    return bg_max2(pw, 0.0) / u;
}

/* motor.map_loss: L(w, T1) = T1 - T2, T2 = T1 - T_map(w, T2) tanh(w/eps); a = (w, t1). */
static double bgk_motor_map_loss(const double *p, const double *a) {
    double w = a[0], t1 = a[1];
    return t1 - bg_motor_solve(bg_motor_mech_map, p, t1, w);
}

/* motor.map_residual: max(T_map(w, T2) |w| (1 - tanh(|w|/eps)) + P_CDM(i), 0) / u,
 * i = sqrt(i0^2 + (1 - i0^2) (T2/T_N)^2); a = (u, w, t1, mech_loss). */
static double bgk_motor_map_residual(const double *p, const double *a) {
    double u = a[0], w = a[1], t1 = a[2], mech_loss = a[3];
    double t2 = t1 - mech_loss, aw = fabs(w);
    double pw = bg_motor_table(p + 7, w, t2) * aw * (1.0 - tanh(aw * p[0]));
    if (p[1] != 0.0) {
        double i0 = p[5], tau = t2 / p[6];
        double i = sqrt(i0 * i0 + (1.0 - i0 * i0) * tau * tau);
        pw += p[2] + (p[3] + p[4] * i) * i;
    }
    return bg_max2(pw, 0.0) / u;
}
