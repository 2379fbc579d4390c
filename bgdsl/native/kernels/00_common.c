/* Helpers shared by the kernels and the generated code (bgdsl/native). Every kernel has the
 * signature  double bgk_NAME(const double *p, const double *a):  p is the parameter block packed
 * once by the kernel's Python packer (constants, precomputed factors, tables), a the run-time
 * arguments in the order of the Python callable's arguments. */
#include <math.h>
#include <stddef.h>

#define BG_UNUSED __attribute__((unused))
/* Kernels called many times per RHS are inlined into it: with -fno-math-errno the compiler then
 * shares what calls with the same arguments compute (log n, tanh(ω/ε) of the bearings on one
 * shaft, the crank-angle cell of every table row of a mechanism). */
#define BG_INLINE static inline __attribute__((always_inline)) BG_UNUSED

static inline BG_UNUSED double bg_sign(double x) { return x > 0 ? 1.0 : (x < 0 ? -1.0 : 0.0 * x); }
/* Python's min(a, b) returns a unless b < a; max(a, b) returns a unless b > a (NaN kept alike). */
static inline BG_UNUSED double bg_min2(double a, double b) { return b < a ? b : a; }
static inline BG_UNUSED double bg_max2(double a, double b) { return b > a ? b : a; }
/* x ** n for a small integer n, as repeated products (Python's float ** int is pow; the results
 * agree to the last bit or two). */
static inline BG_UNUSED double bg_powi(double x, int n) {
    int m = n < 0 ? -n : n;
    double r = 1.0, b = x;
    while (m) { if (m & 1) r *= b; b *= b; m >>= 1; }
    return n < 0 ? 1.0 / r : r;
}
/* hypot as √(x² + y²): glibc's hypot is correctly rounded but costs several times more (it was a
 * fifth of the loom's RHS); this form differs from Python's math.hypot by an ulp or so and
 * overflows only above ~1e154, far beyond any force or speed a model carries. */
static inline BG_UNUSED double bg_hypot(double x, double y) { return sqrt(x * x + y * y); }
/* Multilinear interpolation in a table of the model on a grid of d <= 3 axes, the same cell by cell
 * as bgdsl.ir.tables.interpolate (the generated Python's): n[k] points on axis k, ax[k] strictly
 * increasing, v the values in C order (last axis fastest), x the d arguments. outside: 0 clamp,
 * 1 extrapolate (the end cell's law continued), 2 error: NaN, so that the integrator rejects the
 * step and the run stops at a non-finite derivative unless a smaller step stays inside. */
static BG_UNUSED double bg_table(int d, const int *n, const double *const *ax, const double *v, int outside,
                                 const double *x) {
    int idx[3];
    double w[3];
    for (int k = 0; k < d; k++) {
        const double *a = ax[k];
        int m = n[k];
        double xk = x[k];
        if (!(xk >= a[0] && xk <= a[m - 1])) {
            if (xk != xk || outside == 2) return NAN;
            if (outside == 0) xk = xk < a[0] ? a[0] : a[m - 1];
        }
        int lo = 0, hi = m;  /* Python's bisect_right(a, xk) */
        while (lo < hi) {
            int mid = (lo + hi) / 2;
            if (xk < a[mid]) hi = mid; else lo = mid + 1;
        }
        int i = lo - 1;
        if (i < 0) i = 0;
        if (i > m - 2) i = m - 2;
        idx[k] = i;
        w[k] = (xk - a[i]) / (a[i + 1] - a[i]);
    }
    double total = 0.0;
    for (int c = 0; c < (1 << d); c++) {
        double weight = 1.0;
        long index = 0;
        for (int k = 0; k < d; k++) {
            int up = (c >> k) & 1;
            weight *= up ? w[k] : 1.0 - w[k];
            index = index * n[k] + idx[k] + up;
        }
        total += weight * v[index];
    }
    return total;
}
