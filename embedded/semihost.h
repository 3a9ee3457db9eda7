/* ARM semihosting (BKPT 0xAB on Cortex-M): the replay program's only I/O. */
#ifndef SEMIHOST_H
#define SEMIHOST_H

void semihost_write0(const char *s);     /* SYS_WRITE0: a NUL-terminated string */
void semihost_exit(int code) __attribute__((noreturn));  /* SYS_EXIT(_EXTENDED) */

#endif
