/* C twins of bgdsl.library.bearing's run-time laws (packers: bgdsl/native/pack_bearing.py).
 * Every constant comes precomputed in p (read from the Python closure's cells), so these are the
 * per-call lines of the closures (same branches; Python's `x ** y` as pow, math.exp/log/sin/tanh as
 * their libm namesakes, except where a comment says how two calls are merged into one). */

/* ---- skf_torque: T(w, Fr, Fa) = M(|w|, |Fr|, |Fa|) * tanh(w / eps), SKF four-component model.
 * p layout (pack_skf): kind (0 DGBB, 1 ACBB, 2 CRB), drag flag, the common constants, then the
 * kind's own constants. */
enum {
    SKF_KIND, SKF_DRAG, SKF_KN, SKF_INV_EPS, SKF_C_ISH, SKF_C_RS, SKF_C_BL, SKF_NU06, SKF_SL_EHL,
    SKF_SL_D, SKF_SL_BL, SKF_SEAL, SKF_DA, SKF_DB, SKF_K0 /* first kind-specific slot */
};
/* deep groove ball: g_rr, g_sl0, g_sl1, s2, inv_c0, alpha, five_thirds, R2 (the closure's 1/3 power is cbrt) */
enum {
    SKF_DG_G_RR = SKF_K0, SKF_DG_G_SL0, SKF_DG_G_SL1, SKF_DG_S2, SKF_DG_INV_C0, SKF_DG_ALPHA,
    SKF_DG_FIVE_THIRDS, SKF_DG_R2
};
/* angular contact ball: g_rr, g_sl, fg_rr, fg_sl, four_thirds, R2, S2 */
enum {
    SKF_AC_G_RR = SKF_K0, SKF_AC_G_SL, SKF_AC_FG_RR, SKF_AC_FG_SL, SKF_AC_FOUR_THIRDS, SKF_AC_R2, SKF_AC_S2
};
/* cylindrical roller: g_rr, sa, sr */
enum { SKF_CR_G_RR = SKF_K0, SKF_CR_SA, SKF_CR_SR };

BG_INLINE double bgk_bearing_skf_torque(const double *p, const double *a) {
    const double w = a[0];
    double Fr = a[1], Fa = a[2];
    const int kind = (int)p[SKF_KIND];
    /* G_rr = g_rr·X^e is carried as its logarithm l_rr = e·ln X: it only multiplies
     * n^0.6·exp(−c_rs·n), so the three factors become one exp (the closures' pow and exp, merged;
     * a few ulp apart). X = 0 gives l_rr = −∞ and G_rr = 0, as 0 ** e does. */
    double g_rr, l_rr, G_sl, n, n2 = 0.0;
    /* the Python closures fold |.| with a test, not fabs: -0.0 stays -0.0 (pow gives +0 alike) */
    if (Fr < 0.0) Fr = -Fr;
    if (kind == 0) {
        /* DGBB: SKF's two rows, the Fa = 0 row only when Fa is exactly 0 (bearing.py reading 3) */
        g_rr = p[SKF_DG_G_RR];
        if (Fa == 0.0) {
            /* Fr^0.54 and Fr^(5/3) from one logarithm */
            const double lf = log(Fr);
            l_rr = 0.54 * lf;
            G_sl = p[SKF_DG_G_SL0] * exp(p[SKF_DG_FIVE_THIRDS] * lf);
        } else {
            double s, fa2;
            if (Fa < 0.0) Fa = -Fa;
            s = sin(p[SKF_DG_ALPHA] * pow(Fa * p[SKF_DG_INV_C0], 0.24));  /* sin(alpha_F) */
            fa2 = Fa * Fa;
            l_rr = 0.54 * log(Fr + p[SKF_DG_R2] / s * Fa);
            G_sl = p[SKF_DG_G_SL1] * cbrt(bg_powi(Fr, 5) + p[SKF_DG_S2] / s * fa2 * fa2);
        }
        n = (w >= 0.0 ? w : -w) * p[SKF_KN];
    } else if (kind == 1) {
        /* ACBB: the speed-dependent loads Fg_rr = R3*dm^4*n^2, Fg_sl = S3*dm^4*n^2 */
        if (Fa < 0.0) Fa = -Fa;
        n = (w >= 0.0 ? w : -w) * p[SKF_KN];
        n2 = n * n;
        g_rr = p[SKF_AC_G_RR];
        l_rr = 0.54 * log(Fr + p[SKF_AC_FG_RR] * n2 + p[SKF_AC_R2] * Fa);
        G_sl = p[SKF_AC_G_SL] * (pow(Fr + p[SKF_AC_FG_SL] * n2, p[SKF_AC_FOUR_THIRDS])
                                 + p[SKF_AC_S2] * pow(Fa, p[SKF_AC_FOUR_THIRDS]));
    } else {
        /* CRB: G_rr = R1*dm^2.41*Fr^0.31, G_sl = S1*dm^0.9*Fa + S2*dm*Fr */
        if (Fa < 0.0) Fa = -Fa;
        g_rr = p[SKF_CR_G_RR];
        l_rr = 0.31 * log(Fr);
        G_sl = p[SKF_CR_SA] * Fa + p[SKF_CR_SR] * Fr;
        n = (w >= 0.0 ? w : -w) * p[SKF_KN];
    }
    double M;
    if (n > 0.0) {
        /* M = G_rr*nu^0.6*n^0.6*phi_rs/(1 + c_ish*n^1.28) + G_sl*(mu_EHL + (mu_bl - mu_EHL)*phi_bl)
         *     + M_seal [+ a*n^2 + b*n^0.621] */
        const double ln = log(n);
        M = (g_rr * p[SKF_NU06] * exp(l_rr + 0.6 * ln - p[SKF_C_RS] * n) / (1.0 + p[SKF_C_ISH] * exp(1.28 * ln))
             + G_sl * (p[SKF_SL_EHL] + p[SKF_SL_D] * exp(-p[SKF_C_BL] * exp(1.4 * ln))) + p[SKF_SEAL]);
        if (p[SKF_DRAG] != 0.0)  /* da*n2 (ACBB) and da*n*n (the others) round differently */
            M += (kind == 1 ? p[SKF_DA] * n2 : p[SKF_DA] * n * n) + p[SKF_DB] * exp(0.621 * ln);
    } else {
        /* standstill (and NaN speed): M_rr = 0, phi_bl = 1 */
        M = G_sl * p[SKF_SL_BL] + p[SKF_SEAL];
    }
    return M * tanh(w * p[SKF_INV_EPS]);
}

/* ---- map_torque: trilinear T(|w|, |Fr|, |Fa|) on the table grid, clamped at its edges (the edge
 * value is held), times tanh(w / eps).
 * p layout (pack_map): inv_eps, nw, nr, na (sizes after the closure doubled one-value axes),
 * then the axes w[nw], r[nr], a[na], their inverse spacings iw[nw-1], ir[nr-1], ia[na-1], and the
 * values t[nw*nr*na] (Fa fastest). */

/* Python's bisect_right(xs, x) - 1 for xs[0] < x < xs[n-1], the cell index. A NaN x (for which the
 * Python closure raises IndexError) ends at n - 1; it is held to n - 2 so no read leaves the table,
 * and the NaN propagates into the result. */
BG_INLINE size_t bearing_map_cell(const double *xs, size_t n, double x) {
    size_t lo = 0, hi = n;
    while (lo < hi) {
        size_t mid = (lo + hi) / 2;
        if (x < xs[mid]) hi = mid; else lo = mid + 1;
    }
    return lo == 0 ? 0 : (lo - 1 > n - 2 ? n - 2 : lo - 1);
}

/* One axis of the lookup: index and fraction, clamped (x <= first: 0, 0; x >= last: n-2, 1). */
BG_INLINE void bearing_map_axis(const double *xs, const double *inv, size_t n, double x,
                                  size_t *idx, double *frac) {
    if (x <= xs[0]) {
        *idx = 0; *frac = 0.0;
    } else if (x >= xs[n - 1]) {
        *idx = n - 2; *frac = 1.0;
    } else {
        size_t i = bearing_map_cell(xs, n, x);
        *idx = i; *frac = (x - xs[i]) * inv[i];
    }
}

BG_INLINE double bgk_bearing_map_torque(const double *p, const double *a) {
    const double w = a[0], Fr = a[1], Fa = a[2];
    const size_t nw = (size_t)p[1], nr = (size_t)p[2], na = (size_t)p[3];
    const double *ws = p + 4, *rs = ws + nw, *as = rs + nr;
    const double *iws = as + na, *irs = iws + (nw - 1), *ias = irs + (nr - 1);
    const double *vals = ias + (na - 1);
    const size_t s_r = na, s_w = nr * na;
    size_t i, j, k;
    double u, v, s;
    bearing_map_axis(ws, iws, nw, w >= 0.0 ? w : -w, &i, &u);
    bearing_map_axis(rs, irs, nr, Fr >= 0.0 ? Fr : -Fr, &j, &v);
    bearing_map_axis(as, ias, na, Fa >= 0.0 ? Fa : -Fa, &k, &s);
    size_t b = i * s_w + j * s_r + k;
    const double c00 = vals[b] + s * (vals[b + 1] - vals[b]);
    const double c01 = vals[b + s_r] + s * (vals[b + s_r + 1] - vals[b + s_r]);
    b += s_w;
    const double c10 = vals[b] + s * (vals[b + 1] - vals[b]);
    const double c11 = vals[b + s_r] + s * (vals[b + s_r + 1] - vals[b + s_r]);
    const double c0 = c00 + v * (c01 - c00);
    return (c0 + u * (c10 + v * (c11 - c10) - c0)) * tanh(w * p[0]);
}
