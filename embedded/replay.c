/* Replays the golden trace (trace.h, from embedded/golden_trace.py) through the float C
 * step on a bare-metal Cortex-M4F (QEMU mps2-an386) and prints every output through
 * semihosting, as the exact bit patterns of the floats:
 *
 *   S <step> <fault> <tau[0..n-1]> <Fe[0..2]> <systick ticks of the step call>
 *
 * With REPLAY_POSE 1 (embedded/replay_pose.c, which includes this file) it replays the pose
 * trace (trace_pose.h, from embedded/pose_step.py) through the pose step instead, Fe[0..5].
 *
 * plus one "C <ticks>" calibration line (a loop of a known instruction count) and an
 * "E <state bytes> <config bytes>" line. embedded/run.py compares the outputs with the
 * double-precision Python step and turns ticks into an instruction-count proxy.
 *
 * SysTick counts the processor clock, which under QEMU -icount is tied to the number of
 * executed instructions (not to cycles): the tick counts are a proxy, not a timing. */
#ifndef REPLAY_POSE
#define REPLAY_POSE 0
#endif
#include <stdint.h>
#include <string.h>

#include "semihost.h"
#if REPLAY_POSE
#include "trace_pose.h"
#define FE_N 6
#else
#include "trace.h"
#define FE_N 3
#endif

#define SYST_CSR (*(volatile uint32_t *)0xE000E010u)
#define SYST_RVR (*(volatile uint32_t *)0xE000E014u)
#define SYST_CVR (*(volatile uint32_t *)0xE000E018u)
#define CALIBRATION_LOOPS 200000u

static STEP_STATE state;            /* one arm's state: the RAM the step needs */

static char *put_hex(char *p, uint32_t v)
{
    int k;
    *p++ = ' ';
    for (k = 28; k >= 0; k -= 4) {
        *p++ = "0123456789abcdef"[(v >> k) & 0xFu];
    }
    return p;
}

static uint32_t bits(STEP_REAL x)
{
    uint32_t u;
    memcpy(&u, &x, sizeof u);
    return u;
}

static uint32_t now(void)
{
    return SYST_CVR;
}

static uint32_t elapsed(uint32_t t0, uint32_t t1)
{
    return (t0 - t1) & 0x00FFFFFFu;  /* SysTick counts down, 24 bits */
}

/* 2 instructions per iteration (subs, bne) plus one mov: 2 * CALIBRATION_LOOPS + 1 */
static void calibration_loop(void)
{
    uint32_t n = CALIBRATION_LOOPS;
    __asm volatile ("1:\n\tsubs %0, %0, #1\n\tbne 1b" : "+r"(n) : : "cc");
}

int main(void)
{
    STEP_CONFIG cfg;
    STEP_REAL tau[STEP_N], Fe[FE_N];
#if REPLAY_POSE
    STEP_REAL Xd0[6] = {0}, Xdd0[6] = {0};
#endif
    char line[16 + 9 * (STEP_N + 2 * FE_N)];
    char *p;
    uint32_t t0, t1;
    int k, i, rc, code;

    STEP_CONFIG_DEFAULT(&cfg);
    cfg.period = TRACE_PERIOD;
#if REPLAY_POSE
    cfg.space = STEP_SPACE;
    rc = STEP_POSE_INIT(&state, &cfg, trace_M0, trace_B0, trace_K0, NULL, NULL, NULL, 0);
#else
    rc = STEP_INIT(&state, &cfg, trace_M0, trace_B0, trace_K0);
#endif
    if (rc != 0) {
        semihost_write0("init failed: ");
        semihost_write0(STEP_CONFIG_MESSAGE(rc));
        semihost_write0("\n");
        return 2;
    }
    SYST_RVR = 0x00FFFFFFu;
    SYST_CVR = 0u;
    SYST_CSR = 5u;                   /* enable, processor clock, no interrupt */

    t0 = now();
    calibration_loop();
    t1 = now();
    p = line;
    *p++ = 'C';
    p = put_hex(p, elapsed(t0, t1));
    p = put_hex(p, 2u * CALIBRATION_LOOPS + 1u);
    *p++ = '\n';
    *p = '\0';
    semihost_write0(line);

    for (k = 0; k < TRACE_STEPS; ++k) {
        if (trace_event[k] == TRACE_EVENT_RESET) {
            STEP_RESET(&state);
        } else if (trace_event[k] == TRACE_EVENT_GAINS) {
#if REPLAY_POSE
            rc = STEP_POSE_SET_IMPEDANCE(&state, trace_M1, trace_B1, trace_K1);
#else
            rc = STEP_SET_IMPEDANCE(&state, trace_M1, trace_B1, trace_K1);
#endif
            if (rc != 0) {
                semihost_write0("set_impedance failed\n");
                return 2;
            }
        }
        t0 = now();
#if REPLAY_POSE
        code = STEP_POSE(&state, trace_t[k], trace_now[k], trace_counts[k], trace_edges[k], NULL,
                         trace_X0, Xd0, Xdd0, tau, Fe);
#else
        code = STEP_STEP(&state, trace_t[k], trace_now[k], trace_counts[k], trace_edges[k], NULL,
                         &trace_ref[k][0], &trace_ref[k][3], &trace_ref[k][6], tau, Fe);
#endif
        t1 = now();
        p = line;
        *p++ = 'S';
        p = put_hex(p, (uint32_t)k);
        p = put_hex(p, (uint32_t)code);
        for (i = 0; i < STEP_N; ++i) {
            p = put_hex(p, bits(tau[i]));
        }
        for (i = 0; i < FE_N; ++i) {
            p = put_hex(p, bits(Fe[i]));
        }
        p = put_hex(p, elapsed(t0, t1));
        *p++ = '\n';
        *p = '\0';
        semihost_write0(line);
    }
    p = line;
    *p++ = 'E';
    p = put_hex(p, (uint32_t)sizeof(STEP_STATE));
    p = put_hex(p, (uint32_t)sizeof(STEP_CONFIG));
    *p++ = '\n';
    *p = '\0';
    semihost_write0(line);
    return 0;
}
