/*
 * fuzz_sequence.c - libFuzzer harness for ehss_e2e_sequence (generated ehss_can.c).
 *
 * Input: bytes 0..3 are the start state (last, have_last, resync, have_resync: any bytes, so
 * states no sequence of calls can reach are covered for undefined behaviour too; bit 7 of
 * byte 1 set: start from a reachable state, counters modulo 15, flags 0/1, no jump remembered
 * without a last counter), then one alive counter per byte, each checked in turn on the same
 * state.
 * Asserts, for every call (MAX = EHSS_CAN_MAX_DELTA_COUNTER, step(r) = (alive - r) mod 15):
 *   - the result is EHSS_E2E_OK, _REPEATED, _BAD_COUNTER or _WRONG_SEQUENCE, and *lost is 0
 *     unless it is OK;
 *   - a counter above 14 is EHSS_E2E_BAD_COUNTER; BAD_COUNTER and REPEATED leave the state
 *     byte-for-byte untouched;
 *   - WRONG_SEQUENCE keeps last and have_last and remembers the counter (resync = alive,
 *     have_resync = 1);
 *   - OK sets last = alive, have_last = 1, have_resync = 0, *lost <= MAX - 1;
 *   - from a reachable state the result is the one the rule gives: no last counter: OK, lost 0;
 *     step(last) = 0: REPEATED; 1..MAX: OK, lost step - 1; above MAX: OK with lost
 *     step(resync) - 1 if a jump is remembered and step(resync) is 1..MAX, else
 *     WRONG_SEQUENCE (so a counter behind the last, or more than MAX ahead, never runs
 *     anything); after OK the same counter again is REPEATED;
 *   - no undefined behaviour (ASan + UBSan, no recovery).
 */
#include "fuzz_common.h"
#include "ehss_can.h"

static uint8_t step_from(uint8_t ref, uint8_t alive)
{
    return (uint8_t)((alive + (EHSS_CAN_ALIVE_MAX + 1u) - ref) % (EHSS_CAN_ALIVE_MAX + 1u));
}

/* The rule, written out separately from the generated code: the expected result and lost. */
static int expected(const ehss_e2e_rx_t *rx, uint8_t alive, uint8_t *lost)
{
    uint8_t s;
    *lost = 0u;
    if (alive > EHSS_CAN_ALIVE_MAX) {
        return EHSS_E2E_BAD_COUNTER;
    }
    if (!rx->have_last) {
        return EHSS_E2E_OK;
    }
    s = step_from(rx->last, alive);
    if (s == 0u) {
        return EHSS_E2E_REPEATED;
    }
    if (s <= EHSS_CAN_MAX_DELTA_COUNTER) {
        *lost = (uint8_t)(s - 1u);
        return EHSS_E2E_OK;
    }
    if (rx->have_resync) {
        s = step_from(rx->resync, alive);
        if (s >= 1u && s <= EHSS_CAN_MAX_DELTA_COUNTER) {
            *lost = (uint8_t)(s - 1u);
            return EHSS_E2E_OK;
        }
    }
    return EHSS_E2E_WRONG_SEQUENCE;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    fuzz_in_t in = {data, size};
    ehss_e2e_rx_t rx, before;
    uint8_t b0 = fuzz_u8(&in);
    uint8_t b1 = fuzz_u8(&in);
    uint8_t b2 = fuzz_u8(&in);
    uint8_t b3 = fuzz_u8(&in);
    int reachable = (b1 & 0x80u) != 0u;
    memset(&rx, 0, sizeof rx);
    if (reachable) {
        rx.last = (uint8_t)(b0 % (EHSS_CAN_ALIVE_MAX + 1u));
        rx.have_last = (uint8_t)(b1 & 1u);
        rx.resync = (uint8_t)(b2 % (EHSS_CAN_ALIVE_MAX + 1u));
        rx.have_resync = (uint8_t)(rx.have_last & b3 & 1u);
    } else {
        rx.last = b0;
        rx.have_last = b1;
        rx.resync = b2;
        rx.have_resync = b3;
    }
    while (in.n > 0u) {
        uint8_t alive = fuzz_u8(&in);
        uint8_t lost = 0xEEu;
        uint8_t want_lost = 0u;
        int want = 0;
        int rc;
        memcpy(&before, &rx, sizeof rx);
        if (reachable) {
            want = expected(&rx, alive, &want_lost);
        }
        rc = ehss_e2e_sequence(&rx, alive, &lost);
        FUZZ_CHECK(rc == EHSS_E2E_OK || rc == EHSS_E2E_REPEATED || rc == EHSS_E2E_BAD_COUNTER ||
                   rc == EHSS_E2E_WRONG_SEQUENCE);
        FUZZ_CHECK(rc == EHSS_E2E_OK || lost == 0u);
        if (alive > EHSS_CAN_ALIVE_MAX) {
            FUZZ_CHECK(rc == EHSS_E2E_BAD_COUNTER);
        }
        if (reachable) {
            FUZZ_CHECK(rc == want && lost == want_lost);
        }
        if (rc == EHSS_E2E_BAD_COUNTER || rc == EHSS_E2E_REPEATED) {
            FUZZ_CHECK(memcmp(&rx, &before, sizeof rx) == 0);
            continue;
        }
        if (rc == EHSS_E2E_WRONG_SEQUENCE) {
            FUZZ_CHECK(rx.last == before.last && rx.have_last == before.have_last);
            FUZZ_CHECK(rx.resync == alive && rx.have_resync == 1u);
            continue;
        }
        FUZZ_CHECK(rx.last == alive && rx.have_last == 1u && rx.have_resync == 0u);
        FUZZ_CHECK(lost <= EHSS_CAN_MAX_DELTA_COUNTER - 1u);
        if (reachable) {
            memcpy(&before, &rx, sizeof rx);
            FUZZ_CHECK(ehss_e2e_sequence(&rx, alive, &lost) == EHSS_E2E_REPEATED);
            FUZZ_CHECK(memcmp(&rx, &before, sizeof rx) == 0);
        }
    }
    return 0;
}
