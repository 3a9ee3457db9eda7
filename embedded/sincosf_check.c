/* Error of the float sincos kernel of a --c-scalar float model, on the host.
 *
 *   cc -std=c99 -O2 -DMODEL_C='"tachi_dd3.c"' -DSINCOS=tachi_dd3_sincos sincosf_check.c -lm
 *   ./a.out LO HI STRIDE
 *
 * Every float x in [LO, HI] (bit patterns stepped by STRIDE; 1 = every float) goes
 * through the kernel; the reference is libm's double sin/cos of the same x (error
 * < 1 ulp of double, far below a float ulp). Prints the maximum error in units of the
 * float ulp of the exact value and the maximum absolute error, for sin and cos. The kernel
 * is odd/even in x by construction (the reduction is symmetric), so x >= 0 suffices. */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include MODEL_C

static double ulp_of(double ref)
{
    float r = (float)fabs(ref);
    int e;
    if (r < 1.17549435e-38f) {
        return ldexp(1.0, -149);
    }
    (void)frexpf(r, &e);             /* r = m * 2^e, 0.5 <= m < 1 */
    return ldexp(1.0, e - 24);
}

int main(int argc, char **argv)
{
    float lo = argc > 1 ? strtof(argv[1], NULL) : 0.0f;
    float hi = argc > 2 ? strtof(argv[2], NULL) : 8192.0f;
    uint32_t stride = argc > 3 ? (uint32_t)strtoul(argv[3], NULL, 10) : 1u;
    uint32_t u, u_hi;
    double smax = 0.0, cmax = 0.0, sabs = 0.0, cabs = 0.0;
    float sx = 0.0f, cx = 0.0f;
    unsigned long long count = 0;
    memcpy(&u, &lo, 4);
    memcpy(&u_hi, &hi, 4);
    for (; u <= u_hi; u += stride) {
        float x, s, c;
        double rs, rc, es, ec;
        memcpy(&x, &u, 4);
        SINCOS(x, &s, &c);
        rs = sin((double)x);
        rc = cos((double)x);
        es = fabs((double)s - rs);
        ec = fabs((double)c - rc);
        if (es / ulp_of(rs) > smax) {
            smax = es / ulp_of(rs);
            sx = x;
        }
        if (ec / ulp_of(rc) > cmax) {
            cmax = ec / ulp_of(rc);
            cx = x;
        }
        sabs = es > sabs ? es : sabs;
        cabs = ec > cabs ? ec : cabs;
        ++count;
        if (u > 0xFFFFFFFFu - stride) {
            break;
        }
    }
    printf("{\"count\": %llu, \"sin_ulp\": %.4f, \"sin_ulp_at\": %.9g, \"cos_ulp\": %.4f, "
           "\"cos_ulp_at\": %.9g, \"sin_abs\": %.4g, \"cos_abs\": %.4g}\n",
           count, smax, (double)sx, cmax, (double)cx, sabs, cabs);
    return 0;
}
