/* C twins of bgdsl.library.gear's run-time laws (packers: bgdsl/native/pack_gear.py), the per-call
 * lines of the Python closures operation for operation; the constants are the closures' own. */

/* ---- efficiency_loss: T_loss(w, T_r) = T_r*s*(k_sum/2 + k_diff/2*s), s = tanh(T_r*w/p_eps).
 * p: half_sum, half_diff, inv (= 1/p_eps). a: w, torque. */
BG_INLINE double bgk_gear_efficiency_loss(const double *p, const double *a) {
    const double w = a[0], torque = a[1];
    const double s = tanh(torque * w * p[2]);
    return torque * s * (p[0] + p[1] * s);
}

/* ---- mesh_loss: k = min(mu_mZ*H_V, 0.5) with mu_mZ = c_mu*(k_f*|T_r|/sqrt(v^2 + v_eps^2))^0.2,
 * v = k_v*w; the efficiency law with (k_in, k_mesh) = (k, k/(1-k)) ordered by the torque read;
 * plus the no-load drag T0*w/sqrt(w^2 + w_eps^2) + c0*w when T0 or c0 is nonzero.
 * p: H_V, c_mu, k_f, k_v, v_eps2, inv_p, T0, c0, w_eps2, reads (1: T_r is the input torque T_a).
 * a: w, torque. */
BG_INLINE double bgk_gear_mesh_loss(const double *p, const double *a) {
    const double w = a[0], torque = a[1];
    const double H_V = p[0], c_mu = p[1], k_f = p[2], k_v = p[3], v_eps2 = p[4], inv_p = p[5];
    const double T0 = p[6], c0 = p[7], w_eps2 = p[8];
    const double v = k_v * w;
    const double mu = c_mu * pow(k_f * fabs(torque) / sqrt(v * v + v_eps2), 0.2);
    const double k = bg_min2(mu * H_V, 0.5);  /* Python min(mu*H_V, 0.5), NaN kept alike */
    const double k_mesh = k / (1.0 - k), k_in = k;
    const double fwd = p[9] != 0.0 ? k_in : k_mesh, rev = p[9] != 0.0 ? k_mesh : k_in;
    const double s = tanh(torque * w * inv_p);
    double out = torque * s * (0.5 * (fwd + rev) + 0.5 * (fwd - rev) * s);
    if (T0 != 0.0 || c0 != 0.0)  /* Python `if T0 or c0` (a NaN is true there too) */
        out += T0 * w / sqrt(w * w + w_eps2) + c0 * w;
    return out;
}
