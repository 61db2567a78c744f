/*
 * The plain C baseline of the benchmark (scripts/bench.sh builds it with the machine's `cc -O2` into a shared
 * library that the Rust benchmark loads and times alternately with SegwayPlant).
 *
 * What a C programmer would write for the same job: the nonlinear plant equations of the model (the paper's pair
 * k1 x'' + k2 cos(theta) theta'' = T + k6 sin(theta) omega^2, k3 cos(theta) x'' + k4 theta'' = k5 sin(theta) - K T,
 * solved by Cramer's rule), one classical RK4 step per communication step, the torque T = -gain . s computed from
 * the state at the start of each step and held over it. No error control: this is the floor, not a replacement.
 */
#include <math.h>

/* k1..k6 and K, in that order: the model's derived coefficients. */
enum { K1, K2, K3, K4, K5, K6, KR, COEFFICIENTS };

static void derivative(const double *c, const double s[4], double torque, double out[4])
{
    double sn = sin(s[2]), cs = cos(s[2]), w2 = s[3] * s[3];
    double det = c[K1] * c[K4] - c[K2] * c[K3] * cs * cs;
    out[0] = s[1];
    out[1] = ((c[K4] + c[KR] * c[K2] * cs) * torque + c[K4] * c[K6] * sn * w2 - c[K2] * c[K5] * sn * cs) / det;
    out[2] = s[3];
    out[3] = (c[K1] * c[K5] * sn - (c[KR] * c[K1] + c[K3] * cs) * torque - c[K3] * c[K6] * cs * sn * w2) / det;
}

/* Advance `state` (x, v, theta, omega) by `steps` communication steps of `h`, one RK4 step each, under the
 * balancing feedback T = -gain . s held over each step. Where `trajectory` is not NULL, the state after step k is
 * written to trajectory[4 k .. 4 k + 3] (the benchmark's check; the timed runs pass NULL). */
void segway_rk4_run(const double coefficients[COEFFICIENTS], const double gain[4], double h, long steps,
                    double state[4], double *trajectory)
{
    double s[4] = {state[0], state[1], state[2], state[3]};
    for (long k = 0; k < steps; k++) {
        double torque = -(gain[0] * s[0] + gain[1] * s[1] + gain[2] * s[2] + gain[3] * s[3]);
        double k1[4], k2[4], k3[4], k4[4], y[4];
        derivative(coefficients, s, torque, k1);
        for (int i = 0; i < 4; i++) y[i] = s[i] + 0.5 * h * k1[i];
        derivative(coefficients, y, torque, k2);
        for (int i = 0; i < 4; i++) y[i] = s[i] + 0.5 * h * k2[i];
        derivative(coefficients, y, torque, k3);
        for (int i = 0; i < 4; i++) y[i] = s[i] + h * k3[i];
        derivative(coefficients, y, torque, k4);
        for (int i = 0; i < 4; i++) s[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        if (trajectory)
            for (int i = 0; i < 4; i++) trajectory[4 * k + i] = s[i];
    }
    for (int i = 0; i < 4; i++) state[i] = s[i];
}
