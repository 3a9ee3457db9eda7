/* Input ring-buffer layout shared by the benchmark harnesses (bench/run.py writes it).
 * One state = NJ-dependent block of doubles:
 *   q[NJ] qd[NJ] qdd[NJ] X0[3] Xd0[3] Xdd0[3] M[9] B[9] K[9] tau[NJ] Fe[3]
 * Matrices are row-major, as in the generated API. */
#ifndef BENCH_STATE_H
#define BENCH_STATE_H

#ifndef NJ
#error "compile with -DNJ=<number of joints>"
#endif

#define OFF_Q    0
#define OFF_QD   (OFF_Q + NJ)
#define OFF_QDD  (OFF_QD + NJ)
#define OFF_X0   (OFF_QDD + NJ)
#define OFF_XD0  (OFF_X0 + 3)
#define OFF_XDD0 (OFF_XD0 + 3)
#define OFF_M    (OFF_XDD0 + 3)
#define OFF_B    (OFF_M + 9)
#define OFF_K    (OFF_B + 9)
#define OFF_TAU  (OFF_K + 9)
#define OFF_FE   (OFF_TAU + NJ)
#define STATE_LEN (OFF_FE + 3)

/* Largest output of any benchmarked function (J is 3 x NJ, I is NJ x NJ, Fe + status = 5). */
#define OUT_MAX (NJ * NJ > 3 * NJ ? (NJ * NJ > 5 ? NJ * NJ : 5) : (3 * NJ > 5 ? 3 * NJ : 5))

#endif
