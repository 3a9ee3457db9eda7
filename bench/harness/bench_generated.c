/* Benchmark harness for the generated C (bench/run.py builds and runs it).
 *
 *   bench_generated check STATES.bin NSTATES OUT.bin
 *       evaluate every benchmarked function once per state and write the outputs
 *       (doubles, function-major, in the order of the table below) for the
 *       agreement checks;
 *   bench_generated time STATES.bin NSTATES CALLS REPEATS [NAME...]
 *       for each repeat and each function (or only the NAMEd ones), time CALLS calls
 *       cycling through the ring of NSTATES states; print "name repeat ns_per_call"
 *       lines.
 *
 * Compile: gcc -std=c99 <opt> -DNJ=3 -DARM_PREFIX=tachi_dd3_ -DARM_HEADER='"tachi_dd3.h"'
 *          bench_generated.c noop.c <arm>.c -lm
 * The generated functions live in their own translation unit, so the compiler
 * cannot inline them into the loop or hoist anything out of it; every call reads
 * a different state and every output feeds a sink that is printed at the end.
 */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "state.h"
#include ARM_HEADER

#define CAT_(a, b) a##b
#define CAT(a, b) CAT_(a, b)
#define FN(name) CAT(ARM_PREFIX, name)

/* An empty function with eq. 8's signature, in its own translation unit (noop.c):
 * the cost of the harness itself (load a state, call, accumulate). */
void bench_noop(const double q[], const double qd[], const double qdd[], const double X0[],
                const double Xd0[], const double Xdd0[], const double M[], const double B[],
                const double K[], double out[]);
/* sin and cos of the NJ joint angles (noop.c): the libm floor of every trig-using function. */
void bench_trig(const double q[], double out[]);

typedef void (*wrap_fn)(const double *s, double *out);

static void w_noop(const double *s, double *o)
{
    bench_noop(s + OFF_Q, s + OFF_QD, s + OFF_QDD, s + OFF_X0, s + OFF_XD0, s + OFF_XDD0,
               s + OFF_M, s + OFF_B, s + OFF_K, o);
}
static void w_trig(const double *s, double *o) { bench_trig(s + OFF_Q, o); }
static void w_tau(const double *s, double *o)
{
    FN(impedance_torque_cartesian)(s + OFF_Q, s + OFF_QD, s + OFF_QDD, s + OFF_X0, s + OFF_XD0,
                                   s + OFF_XDD0, s + OFF_M, s + OFF_B, s + OFF_K, o);
}
static void w_tau_cyl(const double *s, double *o)
{
    FN(impedance_torque_cylindrical)(s + OFF_Q, s + OFF_QD, s + OFF_QDD, s + OFF_X0, s + OFF_XD0,
                                     s + OFF_XDD0, s + OFF_M, s + OFF_B, s + OFF_K, o);
}
static void w_inertia(const double *s, double *o) { FN(inertia)(s + OFF_Q, o); }
static void w_fk(const double *s, double *o) { FN(fk_cartesian)(s + OFF_Q, o); }
static void w_jac(const double *s, double *o) { FN(jacobian_cartesian)(s + OFF_Q, o); }
static void w_jdqd(const double *s, double *o) { FN(jdot_qd_cartesian)(s + OFF_Q, s + OFF_QD, o); }
static void w_fest(const double *s, double *o)
{
    FN(force_estimate_cartesian)(s + OFF_Q, s + OFF_QD, s + OFF_QDD, s + OFF_TAU, o, o + 3);
}
static void w_fd(const double *s, double *o)
{
    FN(forward_dynamics_cartesian)(s + OFF_Q, s + OFF_QD, s + OFF_TAU, s + OFF_FE, o);
}

/* checked: written by `check` mode (the noop and trig rows are timing baselines) */
struct entry { const char *name; wrap_fn fn; int nout; int checked; };

static const struct entry table[] = {
    {"noop", w_noop, 1, 0},
    {"trig_floor", w_trig, 2 * NJ, 0},
    {"impedance_torque_cartesian", w_tau, NJ, 1},
    {"inertia", w_inertia, NJ * NJ, 1},
    {"fk_cartesian", w_fk, 3, 1},
    {"jacobian_cartesian", w_jac, 3 * NJ, 1},
    {"jdot_qd_cartesian", w_jdqd, 3, 1},
    {"force_estimate_cartesian", w_fest, 5, 1},
    {"forward_dynamics_cartesian", w_fd, NJ, 1},
    {"impedance_torque_cylindrical", w_tau_cyl, NJ, 1},
};
#define NTABLE ((int)(sizeof table / sizeof table[0]))

static int selected(const char *name, int argc, char **argv)
{
    int i;
    if (argc <= 6)
        return 1;
    for (i = 6; i < argc; i++)
        if (strcmp(argv[i], name) == 0)
            return 1;
    return 0;
}

static double now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e9 + (double)ts.tv_nsec;
}

static double *load_states(const char *path, long n)
{
    FILE *fh = fopen(path, "rb");
    double *buf;
    if (!fh) { perror(path); exit(2); }
    buf = malloc(sizeof(double) * STATE_LEN * (size_t)n);
    if (!buf || fread(buf, sizeof(double) * STATE_LEN, (size_t)n, fh) != (size_t)n) {
        fprintf(stderr, "%s: cannot read %ld states of %d doubles\n", path, n, STATE_LEN);
        exit(2);
    }
    fclose(fh);
    return buf;
}

int main(int argc, char **argv)
{
    long nstates, calls, repeats, k, r;
    int f;
    double *states, out[OUT_MAX + 1];
    double sink = 0.0;
    if (argc < 5) {
        fprintf(stderr, "usage: %s check STATES NSTATES OUT | time STATES NSTATES CALLS REPEATS\n",
                argv[0]);
        return 2;
    }
    nstates = atol(argv[3]);
    if (nstates <= 0 || (nstates & (nstates - 1))) {
        fprintf(stderr, "NSTATES must be a power of two\n");
        return 2;
    }
    states = load_states(argv[2], nstates);
    memset(out, 0, sizeof out);
    if (strcmp(argv[1], "check") == 0) {
        FILE *fo = fopen(argv[4], "wb");
        if (!fo) { perror(argv[4]); return 2; }
        for (f = 0; f < NTABLE; f++)
            for (k = 0; table[f].checked && k < nstates; k++) {
                table[f].fn(states + STATE_LEN * k, out);
                fwrite(out, sizeof(double), (size_t)table[f].nout, fo);
            }
        fclose(fo);
        return 0;
    }
    if (strcmp(argv[1], "time") != 0 || argc < 6) {
        fprintf(stderr, "unknown mode\n");
        return 2;
    }
    calls = atol(argv[4]);
    repeats = atol(argv[5]);
    /* warm-up: every timed function once around the ring */
    for (f = 0; f < NTABLE; f++)
        for (k = 0; selected(table[f].name, argc, argv) && k < nstates; k++) {
            table[f].fn(states + STATE_LEN * k, out);
            sink += out[0];
        }
    for (r = 0; r < repeats; r++)
        for (f = 0; f < NTABLE; f++) {
            const wrap_fn fn = table[f].fn;
            if (!selected(table[f].name, argc, argv))
                continue;
            const int last = table[f].nout - 1;
            const long mask = nstates - 1;
            double t0 = now_ns(), t1;
            for (k = 0; k < calls; k++) {
                fn(states + STATE_LEN * (k & mask), out);
                sink += out[0] + out[last];
            }
            t1 = now_ns();
            printf("%s %ld %.4f\n", table[f].name, r, (t1 - t0) / (double)calls);
        }
    printf("sink %ld %.17g\n", 0L, sink);
    free(states);
    return 0;
}
