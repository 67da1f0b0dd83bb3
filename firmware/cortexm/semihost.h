/*
 * semihost.h - the few ARM semihosting calls the ehss test images use (a debugger or QEMU with
 * -semihosting-config enable=on serves them; on a bare board with no debugger attached a
 * semihosting call stops the core at a BKPT, so never link these into a production image).
 */
#ifndef EHSS_SEMIHOST_H
#define EHSS_SEMIHOST_H

#include <stdint.h>

/* Write a NUL-terminated string to the host's console (SYS_WRITE0, 0x04). */
void ehss_sh_write0(const char *text);

/* End the program with an exit status the host returns to its shell (SYS_EXIT_EXTENDED, 0x20,
 * reason ADP_Stopped_ApplicationExit). Does not return. */
void ehss_sh_exit(uint32_t status) __attribute__((noreturn));

/* Append the decimal form of v to buf at *pos (no NUL); buf must have 12 bytes free. */
void ehss_sh_put_i32(char *buf, uint32_t *pos, int32_t v);

#endif /* EHSS_SEMIHOST_H */
