/* The interface between a model's compiled right-hand side and the integrator (bgdsl/native).
 * The model's translation unit defines bg_model_rhs (and bg_model_vars); rk45.c, compiled once
 * per machine, calls it. Hidden visibility: every model library binds its own. */
#ifndef BGDSL_NATIVE_H
#define BGDSL_NATIVE_H

typedef struct { const double *const *p; const double *u; } bg_ctx;

__attribute__((visibility("hidden"))) int bg_model_rhs(const bg_ctx *ctx, double t, const double *x, double *dx);

#endif
