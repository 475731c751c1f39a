/* The shared body of every drive whose inputs give a body twist held over a
 * step (wmr_fmu.models._base.TwistDrive): the pose lives in the outputs
 * x, y, phi, starts at x0, y0, phi0 and is stepped by wmr_body_step with the
 * integrator enumeration (1 euler, 2 rk2, 3 exact). The including model.c
 * defines twist(inst, &v_x, &v_y, &omega) (or, with TWIST_FORWARD defined, a drive with
 * no lateral velocity: forward(inst, &v, &omega)), extra_outputs(inst) and
 * model_check; this header gives model_init, model_outputs, model_step and
 * the Model Exchange derivatives. */
#ifndef WMR_TWIST_DRIVE_H
#define WMR_TWIST_DRIVE_H

#include <math.h>

#include "wmr_fmu.h"
#include "wmr_math.h"

static void twist(const Instance *inst, double *v_x, double *v_y, double *omega);
static void extra_outputs(Instance *inst);

#ifdef TWIST_FORWARD
static void forward(const Instance *inst, double *v, double *omega);

static void twist(const Instance *inst, double *v_x, double *v_y, double *omega) {
    forward(inst, v_x, omega);
    *v_y = 0.0;
}
#endif

void model_init(Instance *inst) {
    V(x) = V(x0);
    V(y) = V(y0);
    V(phi) = V(phi0);
}

void model_outputs(Instance *inst) { extra_outputs(inst); }

WmrStatus model_step(Instance *inst, double h) {
    double v_x, v_y, omega, q[3] = {V(x), V(y), V(phi)};
    twist(inst, &v_x, &v_y, &omega);
    wmr_body_step(q, v_x * h, v_y * h, omega * h, I(integrator) - 1);
    V(x) = q[0];
    V(y) = q[1];
    V(phi) = q[2];
    return WMR_OK;
}

void model_derivatives(Instance *inst, double dx[]) {
    double v_x, v_y, omega, c = cos(V(phi)), s = sin(V(phi));
    twist(inst, &v_x, &v_y, &omega);
    dx[0] = c * v_x - s * v_y;
    dx[1] = s * v_x + c * v_y;
    dx[2] = omega;
}

#endif
