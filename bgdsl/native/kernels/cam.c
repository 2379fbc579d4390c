/* C twins of bgdsl.library.cam (packers: bgdsl/native/pack_cam.py).
 *
 * Law block (p[0..10], BGCAM_LAW_SIZE entries, same for every kernel of this file):
 *   p[0] law code (0 poly345, 1 cycloidal, 2 harmonic, else poly4567 — _rise)
 *   p[1] h (stroke)   p[2] rise   p[3] t_ret = rise + dwell   p[4] t_end = t_ret + ret
 *   p[5] ret          p[6] phase
 *   p[7] h/rise  p[8] h/rise**2  p[9] -h/ret  p[10] -h/ret**2   (CamLaw._eval's factors)
 */

#define BGCAM_LAW_SIZE 11
#define BGCAM_TWO_PI 6.283185307179586476925286766559  /* Python's 2.0 * math.pi */
#define BGCAM_PI 3.141592653589793238462643383279503   /* math.pi */

/* Python's float x % y for y > 0: fmod, shifted into [0, y) when negative (may round to y);
 * an exact zero is +0.0; NaN and ±inf give NaN (float_rem in CPython). */
BG_INLINE double bgcam_pymod(double x, double y) {
    double mod = fmod(x, y);
    if (mod != 0.0) {  /* NaN counts as nonzero, as `if (mod)` in CPython */
        if ((y < 0) != (mod < 0)) mod += y;
    } else {
        mod = copysign(0.0, y);
    }
    return mod;
}

/* _rise(code)(u): F(u), F'(u), F''(u) of the normalised rise law (same expressions, `**` as pow). */
BG_INLINE void bgcam_rise(int code, double u, double *f, double *d1, double *d2) {
    if (code == 0) {          /* poly345 */
        *f = u * u * u * (10.0 + u * (-15.0 + 6.0 * u));
        *d1 = 30.0 * u * u * pow(1.0 - u, 2.0);
        *d2 = 60.0 * u * (1.0 + u * (-3.0 + 2.0 * u));
    } else if (code == 1) {   /* cycloidal */
        *f = u - sin(BGCAM_TWO_PI * u) / BGCAM_TWO_PI;
        *d1 = 1.0 - cos(BGCAM_TWO_PI * u);
        *d2 = BGCAM_TWO_PI * sin(BGCAM_TWO_PI * u);
    } else if (code == 2) {   /* harmonic */
        *f = 0.5 * (1.0 - cos(BGCAM_PI * u));
        *d1 = 0.5 * BGCAM_PI * sin(BGCAM_PI * u);
        *d2 = 0.5 * pow(BGCAM_PI, 2.0) * cos(BGCAM_PI * u);
    } else {                  /* poly4567 */
        *f = pow(u, 4.0) * (35.0 + u * (-84.0 + u * (70.0 - 20.0 * u)));
        *d1 = 140.0 * pow(u, 3.0) * pow(1.0 - u, 3.0);
        *d2 = 420.0 * u * u * pow(1.0 - u, 2.0) * (1.0 - 2.0 * u);
    }
}

/* CamLaw._eval(theta): s, ds/dθ, d²s/dθ² of the rise–dwell–return–dwell law,
 * θ_m = (θ − phase) mod 2π (Python's %); a NaN θ_m fails every test and lands in the last dwell
 * (0, 0, 0), as in Python. */
BG_INLINE void bgcam_law(const double *p, double theta, double *s, double *d1, double *d2) {
    int code = (int)p[0];
    double tm = bgcam_pymod(theta - p[6], BGCAM_TWO_PI);
    double f, g1, g2;
    if (tm < p[2]) {
        bgcam_rise(code, tm / p[2], &f, &g1, &g2);
        *s = p[1] * f; *d1 = p[7] * g1; *d2 = p[8] * g2;
        return;
    }
    if (tm < p[3]) { *s = p[1]; *d1 = 0.0; *d2 = 0.0; return; }
    if (tm < p[4]) {
        bgcam_rise(code, (tm - p[3]) / p[5], &f, &g1, &g2);
        *s = p[1] * (1.0 - f); *d1 = p[9] * g1; *d2 = p[10] * g2;
        return;
    }
    *s = 0.0; *d1 = 0.0; *d2 = 0.0;
}

/* cam_lift: s(θ).  a = (theta) */
BG_INLINE double bgk_cam_lift(const double *p, const double *a) {
    double s, d1, d2;
    bgcam_law(p, a[0], &s, &d1, &d2);
    return s;
}

/* cam_ratio: ds/dθ(θ), the MTF modulus.  a = (theta) */
BG_INLINE double bgk_cam_ratio(const double *p, const double *a) {
    double s, d1, d2;
    bgcam_law(p, a[0], &s, &d1, &d2);
    return d1;
}

/* cam_loss: T_loss(ω, θ, F), a = (w, theta, force). After the law block:
 *   q[0] R_p  q[1] R_r  q[2] length  q[3] F_pre  q[4] mu_guide  q[5] use_ehl (0/1)
 *   q[6] w_eps²  q[7] k_rs  q[8] k_bear  q[9] m_bear  q[10] c1   (q = p + BGCAM_LAW_SIZE)
 * r = R_p + s, arc = √(r² + s'²), N = max(|F|·arc/r, 2F_pre), ρ_p = arc³/(r² + 2s'² − r s'')
 * (inf when the denominator is 0), ρ_c = ρ_p − R_r, R_u = arc·ρ_c/ρ_p (arc if ρ_p not finite),
 * M = N((k_rs + k_bear)R_u + μ_g s'²/arc) + m_bear R_u,  T = M ω/√(ω² + ε²)
 * + [EHL, N > 0] c1 R_u^1.658 R_x^0.342 (N/(R_x L))^0.0126 L ω (ω² + ε²)^−0.171. */
BG_INLINE double bgk_cam_loss(const double *p, const double *a) {
    const double *q = p + BGCAM_LAW_SIZE;
    const double w = a[0], theta = a[1], force = a[2];
    const double R_p = q[0], R_r = q[1], length = q[2], F_pre = q[3], mu_guide = q[4];
    const double w_eps2 = q[6], k_rs = q[7], k_bear = q[8], m_bear = q[9], c1 = q[10];
    double s, d1, d2;
    bgcam_law(p, theta, &s, &d1, &d2);
    double r = R_p + s;
    double arc = sqrt(r * r + d1 * d1);
    double normal = bg_max2(fabs(force) * arc / r, 2.0 * F_pre);
    double denom = r * r + 2.0 * d1 * d1 - r * d2;
    double rho_p = denom != 0.0 ? pow(arc, 3.0) / denom : INFINITY;
    double rho_c = rho_p - R_r;
    double r_u = isfinite(rho_p) ? arc * rho_c / rho_p : arc;
    double m = normal * ((k_rs + k_bear) * r_u + mu_guide * d1 * d1 / arc) + m_bear * r_u;
    double out = m * w / sqrt(w * w + w_eps2);
    if (q[5] > 0.5 && normal > 0.0) {
        double inv_rx = 1.0 / R_r + ((isfinite(rho_c) && rho_c != 0.0) ? 1.0 / rho_c : 0.0);
        double r_x = inv_rx > 0.0 ? 1.0 / inv_rx : R_r;
        /* |ω|^0.658·sgn ω regularised as ω·(ω² + ε²)^(−0.171) */
        out += c1 * pow(r_u, 1.658) * pow(r_x, 0.342) * pow(normal / (r_x * length), 0.0126) * length
               * w * pow(w * w + w_eps2, -0.171);
    }
    return out;
}
