/*
 * semihost.c - ARM semihosting for M-profile cores: r0 holds the operation, r1 its argument,
 * and `bkpt 0xab` traps to the host (ARM "Semihosting for AArch32 and AArch64", v2.0).
 */
#include "semihost.h"

#define SH_SYS_WRITE0 0x04u
#define SH_SYS_EXIT_EXTENDED 0x20u
#define SH_ADP_STOPPED_APPLICATION_EXIT 0x20026u

static uint32_t sh_call(uint32_t op, const void *arg)
{
    register uint32_t r0 __asm__("r0") = op;
    register const void *r1 __asm__("r1") = arg;
    __asm__ volatile("bkpt 0xab" : "+r"(r0) : "r"(r1) : "memory");
    return r0;
}

void ehss_sh_write0(const char *text)
{
    (void)sh_call(SH_SYS_WRITE0, text);
}

void ehss_sh_exit(uint32_t status)
{
    uint32_t block[2];
    block[0] = SH_ADP_STOPPED_APPLICATION_EXIT;
    block[1] = status;
    (void)sh_call(SH_SYS_EXIT_EXTENDED, block);
    for (;;) {
    }
}

void ehss_sh_put_i32(char *buf, uint32_t *pos, int32_t v)
{
    char tmp[11];
    uint32_t n = 0u;
    uint32_t m;
    if (v < 0) {
        buf[(*pos)++] = '-';
        m = 0u - (uint32_t)v; /* |INT32_MIN| fits in uint32_t */
    } else {
        m = (uint32_t)v;
    }
    do {
        tmp[n++] = (char)('0' + (char)(m % 10u));
        m /= 10u;
    } while (m != 0u);
    while (n != 0u) {
        buf[(*pos)++] = tmp[--n];
    }
}
