/*
 * co_sync.c - SYNC consumer and its watchdog (see co_sync.h).
 */
#include "co_node.h"

uint8_t co_sync_receive(co_node_t *n, const ehss_frame_t *f, uint32_t now_us)
{
    uint8_t taken = 0u;
    if (((n->od.sync_cob_id & 0x80000000u) == 0u) && (f->id == (n->od.sync_cob_id & 0x7FFu))) {
        taken = 1u;
        if (n->nmt.state == CO_NMT_STOPPED) {
            /* taken, not processed */
        } else if (f->len > 1u) {
            co_emcy_report(n, (uint16_t)EHSS_OD_EMCY_SYNC_LENGTH, 0x10u, 0u);
        } else {
            n->sync.seen = 1u;
            n->sync.lost = 0u;
            n->sync.last_us = now_us;
            n->sync.count++;
            if (n->nmt.state == CO_NMT_OPERATIONAL) {
                co_pdo_sync_rx(n);
                ehss_cia408_step(n);
                co_pdo_sync_tx(n, now_us);
            }
        }
    }
    return taken;
}

void co_sync_process(co_node_t *n, uint32_t now_us)
{
    uint32_t cycle = n->od.cycle_period_us;
    /* timeout = EHSS_OD_TIMEOUT_PERIODS cycles, saturated to the clock's half range */
    uint32_t limit = (cycle > (0x7FFFFFFFu / EHSS_OD_TIMEOUT_PERIODS))
                         ? 0x7FFFFFFFu : (cycle * EHSS_OD_TIMEOUT_PERIODS);
    if ((cycle != 0u) && (n->sync.seen != 0u) && (n->sync.lost == 0u) &&
        (n->nmt.state == CO_NMT_OPERATIONAL) && ((uint32_t)(now_us - n->sync.last_us) > limit)) {
        n->sync.lost = 1u;
        ehss_cia408_fault(n, (uint8_t)EHSS_OD_FAULT_SYNC_TIMEOUT);
    }
}
