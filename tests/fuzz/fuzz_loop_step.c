/*
 * fuzz_loop_step.c - libFuzzer harness for ehss_loop_init / ehss_loop_step (generated
 * ehss_ctrl.c).
 *
 * Input: one loop, then records of 17 bytes run as consecutive steps on it: a mode byte
 * (bit 0: compensator_on; bit 1: keep ref/pos inside the sensor range; bit 2: keep the
 * pressures inside it), ref and pos (int32), p1, ps, pr (uint16), little-endian.
 * Asserts, for every step:
 *   - range: the result and u_demand_q15 are in [-32767, 32767], u_cmd_q15 equals the result;
 *   - a fault is reported exactly when the header's conditions hold (a pressure above
 *     EHSS_PRESSURE_MAX_COUNTS, ref or pos outside 0..EHSS_POSITION_MAX_COUNTS, p1 above the
 *     force balance's bound of ps in EHSS_P1_PERIODS steps in a row), and a faulted step
 *     returns 0 with EHSS_FLAG_FAULT set;
 *   - without the compensator the command is the P-loop demand; zero error gives 0;
 *   - steps counts the calls;
 *   - no undefined behaviour (ASan + UBSan, no recovery) for any int32 / uint16 inputs.
 */
#include "fuzz_common.h"
#include "ehss_ctrl.h"

/* manifest.json loop.plausibility (run.py passes them): bound(ps) = max(ps, F + ceil(R ps /
 * 2^16)) + TOL, and whether the check can fire at all */
#ifndef EHSS_FUZZ_P1_F
#define EHSS_FUZZ_P1_F 25000
#define EHSS_FUZZ_P1_R 44984
#define EHSS_FUZZ_P1_TOL 2501
#define EHSS_FUZZ_P1_CHECK 1
#endif

/* The bound as the manifest states it, in 64 bits (not the C's arithmetic). */
static int64_t fuzz_p1_bound(uint16_t ps)
{
    int64_t r = ((int64_t)EHSS_FUZZ_P1_R * ps + 65535) / 65536;
    int64_t b = (int64_t)EHSS_FUZZ_P1_F + r;
    return (b < ps ? ps : b) + EHSS_FUZZ_P1_TOL;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    fuzz_in_t in = {data, size};
    ehss_loop_t loop;
    uint32_t n = 0u;
    uint32_t high = 0u;  /* steps in a row with p1 above the bound (and no range fault) */
    ehss_loop_init(&loop);
    FUZZ_CHECK(loop.fault == 0u && loop.steps == 0u);
    do {
        uint8_t mode = fuzz_u8(&in);
        int32_t ref = fuzz_i32(&in);
        int32_t pos = fuzz_i32(&in);
        uint16_t p1 = fuzz_u16(&in);
        uint16_t ps = fuzz_u16(&in);
        uint16_t pr = fuzz_u16(&in);
        int expect_fault;
        int16_t r;
        if (mode & 2u) {
            ref = (int32_t)((uint32_t)ref % ((uint32_t)EHSS_POSITION_MAX_COUNTS + 1u));
            pos = (int32_t)((uint32_t)pos % ((uint32_t)EHSS_POSITION_MAX_COUNTS + 1u));
        }
        if (mode & 4u) {
            p1 = (uint16_t)(p1 % (EHSS_PRESSURE_MAX_COUNTS + 1u));
            ps = (uint16_t)(ps % (EHSS_PRESSURE_MAX_COUNTS + 1u));
            pr = (uint16_t)(pr % (EHSS_PRESSURE_MAX_COUNTS + 1u));
        }
        loop.compensator_on = (uint8_t)(mode & 1u);
        expect_fault = p1 > EHSS_PRESSURE_MAX_COUNTS || ps > EHSS_PRESSURE_MAX_COUNTS ||
                       pr > EHSS_PRESSURE_MAX_COUNTS || ref < 0 ||
                       ref > EHSS_POSITION_MAX_COUNTS || pos < 0 ||
                       pos > EHSS_POSITION_MAX_COUNTS;
        if (!expect_fault && EHSS_FUZZ_P1_CHECK && (int64_t)p1 > fuzz_p1_bound(ps)) {
            high++;
            expect_fault = high >= EHSS_P1_PERIODS;
        } else {
            high = 0u;
        }
        r = ehss_loop_step(&loop, ref, pos, p1, ps, pr);
        n++;
        FUZZ_CHECK(r >= -32767 && r <= 32767);
        FUZZ_CHECK(loop.u_cmd_q15 == r);
        FUZZ_CHECK(loop.u_demand_q15 >= -32767 && loop.u_demand_q15 <= 32767);
        FUZZ_CHECK(loop.steps == n);
        FUZZ_CHECK((loop.fault != 0u) == (expect_fault != 0));
        FUZZ_CHECK(loop.fault <= EHSS_FAULT_P1_IMPLAUSIBLE);
        if (loop.fault != 0u) {
            FUZZ_CHECK(r == 0);
            FUZZ_CHECK((loop.flags & EHSS_FLAG_FAULT) != 0u);
        } else {
            FUZZ_CHECK((loop.flags & EHSS_FLAG_FAULT) == 0u);
            if (!loop.compensator_on) {
                FUZZ_CHECK(r == loop.u_demand_q15);
            }
            if (ref == pos) {
                FUZZ_CHECK(r == 0 && loop.u_demand_q15 == 0);
            }
            /* the command has the sign of the demand (the compensator is odd, monotone) */
            FUZZ_CHECK((r > 0) == (loop.u_demand_q15 > 0) || r == 0);
            FUZZ_CHECK((r < 0) == (loop.u_demand_q15 < 0) || r == 0);
        }
    } while (in.n > 0u);
    return 0;
}
