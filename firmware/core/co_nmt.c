/*
 * co_nmt.c - NMT slave and heartbeat producer (see co_nmt.h).
 */
#include "co_node.h"

void co_nmt_enter(co_node_t *n, uint8_t state)
{
    uint8_t old = n->nmt.state;
    n->nmt.state = state;
    if (old != state) {
        ehss_cia408_nmt_changed(n);
    }
}

void co_nmt_boot(co_node_t *n, uint32_t now_us)
{
    uint8_t zero = 0u;
    n->nmt.state = CO_NMT_INITIALISING;
    (void)co_node_send(n, 0x700u + EHSS_OD_NODE_ID, &zero, 1u);
    n->nmt.hb_last_us = now_us;
    co_nmt_enter(n, CO_NMT_PRE_OPERATIONAL);
}

void co_nmt_receive(co_node_t *n, const ehss_frame_t *f, uint32_t now_us)
{
    /* two bytes, addressed to all (0) or to this node; anything else is not for it */
    if ((f->len == 2u) && ((f->data[1] == 0u) || (f->data[1] == EHSS_OD_NODE_ID))) {
        switch (f->data[0]) {
        case CO_NMT_CMD_START:
            co_nmt_enter(n, CO_NMT_OPERATIONAL);
            break;
        case CO_NMT_CMD_STOP:
            co_nmt_enter(n, CO_NMT_STOPPED);
            break;
        case CO_NMT_CMD_PRE_OPERATIONAL:
            co_nmt_enter(n, CO_NMT_PRE_OPERATIONAL);
            break;
        case CO_NMT_CMD_RESET_NODE:
            co_node_reset(n, 1u, now_us);
            break;
        case CO_NMT_CMD_RESET_COMM:
            co_node_reset(n, 0u, now_us);
            break;
        default:
            break;          /* an unknown command is ignored (CiA 301) */
        }
    }
}

void co_nmt_process(co_node_t *n, uint32_t now_us)
{
    uint32_t period_us = (uint32_t)n->od.hb_producer_ms * 1000u;
    if ((period_us != 0u) && ((uint32_t)(now_us - n->nmt.hb_last_us) >= period_us)) {
        uint8_t state = n->nmt.state;
        (void)co_node_send(n, 0x700u + EHSS_OD_NODE_ID, &state, 1u);
        n->nmt.hb_last_us = now_us;
    }
}
