/* ARM semihosting calls: r0 = operation, r1 = argument, BKPT 0xAB. QEMU implements them
 * with -semihosting-config enable=on,target=native. */
#include <stdint.h>

#include "semihost.h"

static uint32_t semihost_call(uint32_t op, const void *arg)
{
    register uint32_t r0 __asm("r0") = op;
    register const void *r1 __asm("r1") = arg;
    __asm volatile ("bkpt 0xAB" : "+r"(r0) : "r"(r1) : "memory");
    return r0;
}

void semihost_write0(const char *s)
{
    (void)semihost_call(0x04u, s);
}

void semihost_exit(int code)
{
    /* SYS_EXIT_EXTENDED (0x20): reason ADP_Stopped_ApplicationExit and the exit code,
     * which QEMU passes on as its own exit status */
    static uint32_t block[2];
    block[0] = 0x20026u;
    block[1] = (uint32_t)code;
    (void)semihost_call(0x20u, block);
    for (;;) {
    }
}
