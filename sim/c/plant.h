/* The simulator's plant in C: sim/simulator.py's RK4 over the generated forward dynamics
 * and sim/environments.py's forces, formula for formula (sim/cplant.py builds and calls it).
 *
 * plant.c and plant_env.c are compiled once per generated arm together with the arm's
 * generated C (runtime.clib's sources and shim, derive.cbuild) and -DPLANT_ARM=<module>
 * -DPLANT_N=<joints> -DPLANT_HEADER="<module>.h" -DPLANT_SOURCE_SHA256="<their digest>".
 * C99, no allocation, no hidden state: everything lives in the caller's plant_model. */
#ifndef SIM_PLANT_H
#define SIM_PLANT_H

#define PLANT_MAX_ENV 8       /* environments of a Combined (flattened) */
#define PLANT_NPAR 24         /* parameters per environment */
#define PLANT_MAX_S 16        /* environment states in all */
#define PLANT_MAX_X 64        /* time-sampled inputs per time sample in all */

/* environment kinds (sim.environments classes; sim/cplant.py maps them) */
enum { PLANT_FREE = 0, PLANT_PLANE = 1, PLANT_CYLINDER = 2, PLANT_BALL = 3, PLANT_PENDULUM = 4,
       PLANT_STRIKER = 5, PLANT_PUSH = 6, PLANT_HAND = 7, PLANT_SIGNAL = 8 };

/* return codes of plant_segment / plant_record */
#define PLANT_OK 0
#define PLANT_FD_FAILED 1     /* forward dynamics refused (pivot not > 0): ZeroDivisionError */
#define PLANT_RECORD_FULL 2   /* the record buffer is full */

typedef struct {
    int n, ns;                /* joints, environment states */
    int nenv;                 /* environments (0: none, free space) */
    int combined;             /* 1: forces add up from 0 and states concatenate (Combined) */
    int coulomb;              /* 0: the generated Cr sgn(qd); 1: Cr tanh(qd / cv) instead */
    int has_energy;           /* the environment has energy(): its energy joins E */
    int nx;                   /* time-sampled inputs per time sample (Hand path, ForceSignal) */
    int enc_skip;             /* 1: flag the steps whose encoder level changes (noise-free) */
    double h, cv;             /* integration step (s), tanh width (rad/s) */
    double Cr[PLANT_N];
    double enc_delta[PLANT_N], enc_off[PLANT_N];
    long long enc_level[PLANT_N];     /* the encoders' levels at the segment start */
    int kind[PLANT_MAX_ENV], soff[PLANT_MAX_ENV], xoff[PLANT_MAX_ENV];
    double par[PLANT_MAX_ENV][PLANT_NPAR];
} plant_model;

/* The state and buffers of one segment (m steps at one held torque), set once by Python.
 * x: (2 m + 1) time samples of nx inputs at t_j, t_j + h/2, t_j + h (j = 0 .. m-1).
 * rec: rows [t, q, qd, qdd, x, v, F, s, E, tau] from rec_row on, at most rec_cap rows.
 * tq: m + 1 rows [t, q] (the steps' ends, for the encoders); flags: m flags, 1 where an
 * encoder level changed over that step. */
typedef struct {
    double t;
    double q[PLANT_N], qd[PLANT_N], s[PLANT_MAX_S], tau[PLANT_N];
    const double *x;
    double *rec;
    long long rec_row, rec_cap;
    double *tq;
    int *flags;
    long long k_fine;
    int m, record_every, nflag;
} plant_segment_args;

const char *plant_source_sha256(void);
int plant_max_n(void);
int plant_sizes(int *out);
int plant_segment(const plant_model *mdl, plant_segment_args *a);
int plant_record(const plant_model *mdl, plant_segment_args *a);
int plant_force(const plant_model *mdl, double t, const double *p, const double *v,
                const double *s, const double *x, double *F, double *sd);
double plant_energy_env(const plant_model *mdl, const double *p, const double *s);
double plant_hypot(int n, const double *v);

#endif
