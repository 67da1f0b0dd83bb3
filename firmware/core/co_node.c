/*
 * co_node.c - the CANopen device: dispatch, timers, resets and the SDO write rules (see
 * co_node.h).
 */
#include "co_node.h"

#if EHSS_CTRL_API_VERSION != 3
#error "ehss_ctrl.h has another API version than firmware/core expects: regenerate"
#endif

int co_node_send(co_node_t *n, uint32_t id, const uint8_t *data, uint8_t len)
{
    ehss_frame_t f;
    uint8_t i;
    int rc;
    f.id = id;
    f.len = len;
    for (i = 0u; i < 8u; i++) {
        f.data[i] = (i < len) ? data[i] : 0u;
    }
    if (ehss_port_can_send(&f) == 0) {
        n->tx_ok++;
        rc = 0;
    } else {
        n->tx_failed++;
        rc = -1;
    }
    return rc;
}

void co_node_reset(co_node_t *n, uint8_t all, uint32_t now_us)
{
    n->now_us = now_us;
    ehss_od_defaults_comm(&n->od);
    if (all != 0u) {
        ehss_od_defaults_app(&n->od);
        ehss_cia408_init(n);
    }
    co_hb_consumer_restart(n);
    co_emcy_restart(n);
    n->sdo.state = CO_SDO_IDLE;
    n->sync.seen = 0u;
    n->sync.lost = 0u;
    co_pdo_configure(n);
    co_nmt_boot(n, now_us);
}

void co_node_init(co_node_t *n, uint32_t now_us)
{
    co_node_t z = {0};
    *n = z;
    co_node_reset(n, 1u, now_us);
}

uint8_t co_node_nmt_state(const co_node_t *n)
{
    return n->nmt.state;
}

void co_node_receive(co_node_t *n, const ehss_frame_t *f, uint32_t now_us)
{
    uint8_t taken = 1u;
    n->now_us = now_us;
    n->rx_frames++;
    if (f->id == 0u) {
        co_nmt_receive(n, f, now_us);
    } else {
        taken = co_hb_consumer_receive(n, f, now_us);
    }
    /* stopped: only NMT and heartbeats */
    if ((taken == 0u) && (n->nmt.state != CO_NMT_STOPPED)) {
        taken = co_sync_receive(n, f, now_us);
        if (taken != 0u) {
            /* a SYNC */
        } else if (f->id == (0x600u + EHSS_OD_NODE_ID)) {
            co_sdo_server_receive(n, f, now_us);
            taken = 1u;
        } else {
            taken = co_pdo_receive(n, f);
        }
    }
    if (taken == 0u) {
        n->rx_ignored++;
    }
}

void co_node_process(co_node_t *n, uint32_t now_us)
{
    n->now_us = now_us;
    co_nmt_process(n, now_us);
    co_hb_consumer_process(n, now_us);
    co_sync_process(n, now_us);
    co_sdo_server_process(n, now_us);
    co_pdo_process(n, now_us);
    co_emcy_process(n);
}

/* The rules of each service for a value v (bits of a numeric entry) written into e. */
static uint32_t check_write(co_node_t *n, const ehss_od_entry_t *e, uint32_t v)
{
    uint16_t ix = e->index;
    uint32_t abort = 0u;
    if ((ix >= 0x1400u) && (ix < 0x1C00u)) {
        abort = co_pdo_check_write(n, e, v);
    } else if ((ix == 0x1005u) || (ix == 0x1014u)) {
        /* no SYNC production (bit 30), no 29-bit identifiers (bit 29) */
        abort = ((v & 0x60000000u) != 0u) ? CO_ABORT_VALUE : 0u;
    } else {
        abort = 0u;
    }
    return abort;
}

/* What a written value sets going. */
static void written(co_node_t *n, const ehss_od_entry_t *e)
{
    uint16_t ix = e->index;
    if ((ix == 0x1003u) && (e->sub == 0u)) {
        co_emcy_clear_history(n);
    } else if (ix == 0x1016u) {
        co_hb_consumer_restart(n);
    } else if ((ix >= 0x1400u) && (ix < 0x1C00u)) {
        co_pdo_configure(n);
    } else {
        ehss_cia408_written(n, e);
        ehss_cia408_control(n);
    }
}

uint32_t co_node_write(co_node_t *n, const ehss_od_entry_t *e, const uint8_t *data, uint32_t len)
{
    uint32_t abort = 0u;
    if ((e->attr & EHSS_OD_ATTR_W) == 0u) {
        abort = CO_ABORT_READ_ONLY;
    } else if ((e->attr & EHSS_OD_ATTR_STR) != 0u) {
        if (len > e->size) {
            abort = CO_ABORT_LEN_HIGH;
        } else {
            uint8_t *p = co_od_bytes(&n->od, e);
            uint32_t i;
            for (i = 0u; i < e->size; i++) {
                p[i] = (i < len) ? data[i] : 0u;
            }
        }
    } else if (len != e->size) {
        abort = CO_ABORT_TYPE_LEN;
    } else {
        uint32_t v = co_le_get(data, e->size);
        if (co_od_in_limits(e, v) == 0u) {
            abort = CO_ABORT_VALUE;
        } else {
            abort = check_write(n, e, v);
        }
        if (abort == 0u) {
            co_od_set(&n->od, e, v);
            written(n, e);
        }
    }
    return abort;
}
