/*
 * co_hb_consumer.c - heartbeat consumer (see co_hb_consumer.h).
 */
#include "co_node.h"

void co_hb_consumer_restart(co_node_t *n)
{
    n->hbc.active = 0u;
    n->hbc.lost = 0u;
}

uint8_t co_hb_consumer_receive(co_node_t *n, const ehss_frame_t *f, uint32_t now_us)
{
    uint32_t node = (n->od.hb_consumer >> 16) & 0xFFu;
    uint32_t time_ms = n->od.hb_consumer & 0xFFFFu;
    uint8_t taken = 0u;
    if ((node != 0u) && (node <= 127u) && (time_ms != 0u) && (f->id == (0x700u + node))) {
        taken = 1u;
        if (f->len == 1u) {
            n->hbc.active = 1u;
            n->hbc.lost = 0u;
            n->hbc.state = f->data[0];
            n->hbc.last_us = now_us;
        }
    }
    return taken;
}

void co_hb_consumer_process(co_node_t *n, uint32_t now_us)
{
    uint32_t time_us = (n->od.hb_consumer & 0xFFFFu) * 1000u;
    if ((n->hbc.active != 0u) && (n->hbc.lost == 0u) && (time_us != 0u) &&
        ((uint32_t)(now_us - n->hbc.last_us) > time_us)) {
        n->hbc.lost = 1u;
        ehss_cia408_fault(n, (uint8_t)EHSS_OD_FAULT_HEARTBEAT_LOST);
    }
}
