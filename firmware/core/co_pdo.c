/*
 * co_pdo.c - RPDOs and TPDOs (see co_pdo.h).
 */
#include "co_node.h"

#define COB_NOT_VALID 0x80000000u
#define COB_EXTENDED 0x20000000u

/* The dictionary parameters and the state of PDO i of one direction. */
static ehss_od_pdo_t *params(co_node_t *n, uint8_t tx, uint8_t i)
{
    return (tx != 0u) ? &n->od.tpdo[i] : &n->od.rpdo[i];
}

static co_pdo_t *state(co_node_t *n, uint8_t tx, uint8_t i)
{
    return (tx != 0u) ? &n->tpdo[i] : &n->rpdo[i];
}

/* The entry a mapping value names if a PDO of direction tx may carry it, else NULL with
 * *abort set. */
static const ehss_od_entry_t *mapped(uint32_t m, uint8_t tx, uint32_t *abort)
{
    uint32_t ignored = 0u;
    const ehss_od_entry_t *e = co_od_find((uint16_t)(m >> 16), (uint8_t)((m >> 8) & 0xFFu),
                                          &ignored);
    uint8_t need = (uint8_t)((tx != 0u) ? EHSS_OD_ATTR_TPDO : EHSS_OD_ATTR_RPDO);
    if (e == NULL) {
        *abort = CO_ABORT_NO_OBJECT;
        return NULL;
    }
    if (((e->attr & need) == 0u) || ((m & 0xFFu) != (uint32_t)e->size * 8u)) {
        *abort = CO_ABORT_NO_MAP;
        return NULL;
    }
    return e;
}

static void resolve(co_node_t *n, uint8_t tx, uint8_t i)
{
    ehss_od_pdo_t *p = params(n, tx, i);
    co_pdo_t *s = state(n, tx, i);
    uint8_t j;
    uint32_t abort = 0u;
    s->count = 0u;
    s->bytes = 0u;
    s->pending = 0u;
    s->sent = 0u;
    s->syncs = 0u;
    for (j = 0u; (j < p->count) && (j < EHSS_OD_MAP_MAX); j++) {
        const ehss_od_entry_t *e = mapped(p->map[j], tx, &abort);
        if ((e == NULL) || (((uint32_t)s->bytes + e->size) > 8u)) {
            s->count = 0u;      /* (the writes refuse such a mapping; defaults are checked) */
            s->bytes = 0u;
            return;
        }
        s->entry[s->count] = e;
        s->count++;
        s->bytes = (uint8_t)(s->bytes + e->size);
    }
}

void co_pdo_configure(co_node_t *n)
{
    uint8_t i;
    for (i = 0u; i < EHSS_OD_RPDOS; i++) {
        resolve(n, 0u, i);
    }
    for (i = 0u; i < EHSS_OD_TPDOS; i++) {
        resolve(n, 1u, i);
    }
}

/* The mapped values of an RPDO's data into the dictionary. */
static void apply(co_node_t *n, co_pdo_t *s, const uint8_t *data)
{
    uint8_t j;
    uint8_t pos = 0u;
    for (j = 0u; j < s->count; j++) {
        const ehss_od_entry_t *e = s->entry[j];
        co_od_set(&n->od, e, co_le_get(&data[pos], e->size));
        ehss_cia408_written(n, e);
        pos = (uint8_t)(pos + e->size);
    }
    ehss_cia408_control(n);
    s->frames++;
}

uint8_t co_pdo_receive(co_node_t *n, const ehss_frame_t *f)
{
    uint8_t i;
    for (i = 0u; i < EHSS_OD_RPDOS; i++) {
        ehss_od_pdo_t *p = &n->od.rpdo[i];
        co_pdo_t *s = &n->rpdo[i];
        if (((p->cob_id & COB_NOT_VALID) != 0u) || (f->id != (p->cob_id & 0x7FFu))) {
            continue;
        }
        if (n->nmt.state != CO_NMT_OPERATIONAL) {
            return 1u;
        }
        if (f->len != s->bytes) {
            co_emcy_report(n, (uint16_t)((f->len < s->bytes) ? EHSS_OD_EMCY_PDO_SHORT
                                                               : EHSS_OD_EMCY_PDO_LONG),
                           0x10u, 0u);
            return 1u;
        }
        if (p->type <= 240u) {
            uint8_t k;
            for (k = 0u; k < 8u; k++) {
                s->buf[k] = (k < f->len) ? f->data[k] : 0u;
            }
            s->pending = 1u;
        } else {
            apply(n, s, f->data);
        }
        return 1u;
    }
    return 0u;
}

void co_pdo_sync_rx(co_node_t *n)
{
    uint8_t i;
    for (i = 0u; i < EHSS_OD_RPDOS; i++) {
        if (n->rpdo[i].pending != 0u) {
            n->rpdo[i].pending = 0u;
            apply(n, &n->rpdo[i], n->rpdo[i].buf);
        }
    }
}

/* Pack a TPDO's data; 1 if it differs from what last went out (or nothing went out yet). */
static uint8_t pack(co_node_t *n, co_pdo_t *s)
{
    uint8_t j;
    uint8_t pos = 0u;
    uint8_t changed = (uint8_t)((s->sent == 0u) ? 1u : 0u);
    for (j = 0u; j < 8u; j++) {
        s->buf[j] = 0u;
    }
    for (j = 0u; j < s->count; j++) {
        const ehss_od_entry_t *e = s->entry[j];
        co_le_put(&s->buf[pos], co_od_get(&n->od, e), e->size);
        pos = (uint8_t)(pos + e->size);
    }
    for (j = 0u; j < s->bytes; j++) {
        if (s->buf[j] != s->last[j]) {
            changed = 1u;
        }
    }
    return changed;
}

static void send_tpdo(co_node_t *n, uint8_t i, uint32_t now_us)
{
    co_pdo_t *s = &n->tpdo[i];
    uint8_t j;
    if (co_node_send(n, n->od.tpdo[i].cob_id & 0x7FFu, s->buf, s->bytes) == 0) {
        s->frames++;
    }
    for (j = 0u; j < 8u; j++) {
        s->last[j] = s->buf[j];
    }
    s->sent = 1u;
    s->last_us = now_us;
}

void co_pdo_sync_tx(co_node_t *n, uint32_t now_us)
{
    uint8_t i;
    for (i = 0u; i < EHSS_OD_TPDOS; i++) {
        ehss_od_pdo_t *p = &n->od.tpdo[i];
        co_pdo_t *s = &n->tpdo[i];
        uint8_t changed;
        if (((p->cob_id & COB_NOT_VALID) != 0u) || (p->type > 240u) || (s->count == 0u)) {
            continue;
        }
        changed = pack(n, s);
        if (p->type == 0u) {
            if (changed != 0u) {
                send_tpdo(n, i, now_us);
            }
            continue;
        }
        s->syncs++;
        if (s->syncs >= p->type) {
            s->syncs = 0u;
            send_tpdo(n, i, now_us);
        }
    }
}

void co_pdo_process(co_node_t *n, uint32_t now_us)
{
    uint8_t i;
    if (n->nmt.state != CO_NMT_OPERATIONAL) {
        return;
    }
    for (i = 0u; i < EHSS_OD_TPDOS; i++) {
        ehss_od_pdo_t *p = &n->od.tpdo[i];
        co_pdo_t *s = &n->tpdo[i];
        uint32_t since = (uint32_t)(now_us - s->last_us);
        uint8_t changed;
        if (((p->cob_id & COB_NOT_VALID) != 0u) || (p->type < 254u) || (s->count == 0u)) {
            continue;
        }
        changed = pack(n, s);
        if (((changed != 0u) && ((s->sent == 0u) || (since >= (uint32_t)p->inhibit_100us * 100u)))
            || ((p->event_ms != 0u) && (since >= (uint32_t)p->event_ms * 1000u))) {
            send_tpdo(n, i, now_us);
        }
    }
}

uint32_t co_pdo_check_write(co_node_t *n, const ehss_od_entry_t *e, uint32_t v)
{
    uint8_t tx = (uint8_t)((e->index >= 0x1800u) ? 1u : 0u);
    uint8_t is_map = (uint8_t)(((e->index & 0x0200u) != 0u) ? 1u : 0u);
    uint8_t i = (uint8_t)(e->index & 0x1FFu);
    ehss_od_pdo_t *p;
    if (i >= ((tx != 0u) ? EHSS_OD_TPDOS : EHSS_OD_RPDOS)) {
        return CO_ABORT_NO_OBJECT;
    }
    p = params(n, tx, i);
    if (is_map == 0u) {
        if (e->sub == 1u) {              /* COB-ID */
            uint32_t id = v & 0x7FFu;
            if ((v & COB_EXTENDED) != 0u) {
                return CO_ABORT_VALUE;
            }
            if ((v & COB_NOT_VALID) == 0u) {
                if ((id < 0x181u) || (id > 0x57Fu)) {
                    return CO_ABORT_VALUE;
                }
                if (((p->cob_id & COB_NOT_VALID) == 0u) && (id != (p->cob_id & 0x7FFu))) {
                    return CO_ABORT_VALUE;   /* a valid PDO keeps its identifier */
                }
            }
        } else if (e->sub == 2u) {       /* transmission type */
            if (!((v <= 240u) || (v == 254u) || (v == 255u))) {
                return CO_ABORT_VALUE;
            }
        } else {
            /* inhibit time, event timer: any value */
        }
        return 0u;
    }
    if (n->nmt.state != CO_NMT_PRE_OPERATIONAL) {
        return CO_ABORT_STATE;
    }
    if ((p->cob_id & COB_NOT_VALID) == 0u) {
        return CO_ABORT_UNSUPPORTED;      /* remap only a PDO marked not valid */
    }
    if (e->sub == 0u) {
        uint32_t bits = 0u;
        uint32_t abort = 0u;
        uint32_t j;
        if (v > EHSS_OD_MAP_MAX) {
            return CO_ABORT_VALUE;
        }
        for (j = 0u; j < v; j++) {
            if (mapped(p->map[j], tx, &abort) == NULL) {
                return abort;
            }
            bits += p->map[j] & 0xFFu;
        }
        return (bits > 64u) ? CO_ABORT_MAP_LEN : 0u;
    }
    if (p->count != 0u) {
        return CO_ABORT_UNSUPPORTED;      /* sub-index 0 first: 0 while the entries change */
    }
    if (v == 0u) {
        return 0u;                       /* an unused entry */
    }
    {
        uint32_t abort = 0u;
        return (mapped(v, tx, &abort) == NULL) ? abort : 0u;
    }
}
