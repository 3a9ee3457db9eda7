#include <math.h>

/* An empty function with the eq. 8 signature, compiled in its own translation unit:
 * timing it gives the harness overhead (ring-buffer load, call, sink). */
void bench_noop(const double q[], const double qd[], const double qdd[], const double X0[],
                const double Xd0[], const double Xdd0[], const double M[], const double B[],
                const double K[], double out[]);

void bench_noop(const double q[], const double qd[], const double qdd[], const double X0[],
                const double Xd0[], const double Xdd0[], const double M[], const double B[],
                const double K[], double out[])
{
    (void)qd; (void)qdd; (void)X0; (void)Xd0; (void)Xdd0; (void)M; (void)B; (void)K;
    out[0] = q[0];
}

/* sin and cos of each joint angle: the libm cost that any function using the
 * angles pays at least once (what a trig-free generator could not avoid). */
void bench_trig(const double q[], double out[]);

void bench_trig(const double q[], double out[])
{
    int i;
    for (i = 0; i < NJ; i++) {
        out[i] = sin(q[i]);
        out[NJ + i] = cos(q[i]);
    }
}
