/*
 * vecrun.c - a plain executable around the generated controller, for builds that cannot be
 * loaded into the test process (gcc -m32 for 32-bit x86 PLC runtimes, or any other ABI).
 *
 *   vecrun comp  < records > results   8-byte records: u_q15 (int16), p1, ps, pr (uint16)
 *                                      -> ehss_compensate (int16) per record
 *   vecrun loop  < records > results   16-byte records: ref, pos (int32), p1, ps, pr (uint16),
 *                                      compensator_on (uint8), 1 pad byte
 *                                      -> per step (12 bytes): u_cmd, u_demand (int16), flags,
 *                                      fault (uint8), dp (uint16), steps (uint32)
 *   vecrun abi                         prints sizeof/alignment facts of this build
 * All fields little-endian, decoded byte by byte (no struct layout assumed). Exit 0, or 2 on
 * bad use or a short record.
 */
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "ehss_ctrl.h"

static uint32_t get_u32(const unsigned char *b)
{
    return (uint32_t)b[0] | ((uint32_t)b[1] << 8) | ((uint32_t)b[2] << 16) |
           ((uint32_t)b[3] << 24);
}

static uint16_t get_u16(const unsigned char *b)
{
    return (uint16_t)((unsigned)b[0] | ((unsigned)b[1] << 8));
}

/* two's complement reinterpretation without implementation-defined conversions */
static int32_t to_i32(uint32_t v)
{
    return v <= 0x7FFFFFFFu ? (int32_t)v : (int32_t)(v - 0x80000000u) - INT32_MAX - 1;
}

static int16_t to_i16(uint16_t v)
{
    return (int16_t)(v <= 0x7FFFu ? (int32_t)v : (int32_t)v - 65536);
}

static void put_u16(unsigned char *b, uint16_t v)
{
    b[0] = (unsigned char)(v & 0xFFu);
    b[1] = (unsigned char)(v >> 8);
}

static void put_u32(unsigned char *b, uint32_t v)
{
    b[0] = (unsigned char)(v & 0xFFu);
    b[1] = (unsigned char)((v >> 8) & 0xFFu);
    b[2] = (unsigned char)((v >> 16) & 0xFFu);
    b[3] = (unsigned char)(v >> 24);
}

static uint16_t from_i16(int16_t v)
{
    return (uint16_t)(v < 0 ? (int32_t)v + 65536 : (int32_t)v);
}

static int run_comp(void)
{
    unsigned char in[8];
    unsigned char out[2];
    size_t got;
    while ((got = fread(in, 1, sizeof in, stdin)) == sizeof in) {
        int16_t r = ehss_compensate(to_i16(get_u16(in)), get_u16(in + 2), get_u16(in + 4),
                                    get_u16(in + 6));
        put_u16(out, from_i16(r));
        if (fwrite(out, 1, sizeof out, stdout) != sizeof out) {
            return 2;
        }
    }
    return got == 0u ? 0 : 2;
}

static int run_loop(void)
{
    unsigned char in[16];
    unsigned char out[12];
    size_t got;
    ehss_loop_t loop;
    ehss_loop_init(&loop);
    while ((got = fread(in, 1, sizeof in, stdin)) == sizeof in) {
        int16_t r;
        loop.compensator_on = in[14];
        r = ehss_loop_step(&loop, to_i32(get_u32(in)), to_i32(get_u32(in + 4)), get_u16(in + 8),
                           get_u16(in + 10), get_u16(in + 12));
        put_u16(out, from_i16(r));
        put_u16(out + 2, from_i16(loop.u_demand_q15));
        out[4] = loop.flags;
        out[5] = loop.fault;
        put_u16(out + 6, loop.dp_counts);
        put_u32(out + 8, loop.steps);
        if (fwrite(out, 1, sizeof out, stdout) != sizeof out) {
            return 2;
        }
    }
    return got == 0u ? 0 : 2;
}

int main(int argc, char **argv)
{
    if (argc == 2 && strcmp(argv[1], "comp") == 0) {
        return run_comp();
    }
    if (argc == 2 && strcmp(argv[1], "loop") == 0) {
        return run_loop();
    }
    if (argc == 2 && strcmp(argv[1], "abi") == 0) {
        printf("pointer %u long %u ehss_loop_t %u\n", (unsigned)sizeof(void *),
               (unsigned)sizeof(long), (unsigned)sizeof(ehss_loop_t));
        return 0;
    }
    fprintf(stderr, "usage: vecrun comp|loop|abi < records > results\n");
    return 2;
}
