/* Bare-metal start-up for the Cortex-M4F replay program (QEMU mps2-an386).
 *
 * The vector table holds the initial stack pointer and the reset handler; every other
 * exception spins in Fault_Handler after reporting through semihosting. Reset copies
 * .data from flash, clears .bss, enables the FPU (CP10/CP11 full access in CPACR) and
 * runs main(); main's return value ends QEMU through semihosting SYS_EXIT. */
#include <stdint.h>

#include "semihost.h"

extern uint32_t __etext, __data_start, __data_end, __bss_start, __bss_end, __stack_top;
int main(void);
void Reset_Handler(void);
void Fault_Handler(void);

#define CPACR (*(volatile uint32_t *)0xE000ED88u)

/* The initial stack pointer, then the exception handlers from Reset (1) to SysTick (15). */
struct vector_table {
    const void *initial_sp;
    void (*handler[15])(void);
};

__attribute__((section(".vectors"), used))
static const struct vector_table vectors = {
    &__stack_top,
    {
        Reset_Handler,
        Fault_Handler,      /* NMI */
        Fault_Handler,      /* HardFault */
        Fault_Handler,      /* MemManage */
        Fault_Handler,      /* BusFault */
        Fault_Handler,      /* UsageFault */
        0, 0, 0, 0,
        Fault_Handler,      /* SVCall */
        Fault_Handler,      /* DebugMon */
        0,
        Fault_Handler,      /* PendSV */
        Fault_Handler,      /* SysTick (polled, never enabled as an interrupt) */
    },
};

void Reset_Handler(void)
{
    uint32_t *src = &__etext, *dst = &__data_start;
    while (dst < &__data_end) {
        *dst++ = *src++;
    }
    for (dst = &__bss_start; dst < &__bss_end; ++dst) {
        *dst = 0u;
    }
    CPACR |= (0xFu << 20);          /* CP10, CP11: full access (the single-precision FPU) */
    __asm volatile ("dsb\n\tisb" ::: "memory");
    semihost_exit(main());
}

void Fault_Handler(void)
{
    semihost_write0("FAULT: processor exception\n");
    semihost_exit(3);
}
