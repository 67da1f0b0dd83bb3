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
    const ehss_od_entry_t *found = NULL;
    if (e == NULL) {
        *abort = CO_ABORT_NO_OBJECT;
    } else if (((e->attr & need) == 0u) || ((m & 0xFFu) != ((uint32_t)e->size * 8u))) {
        *abort = CO_ABORT_NO_MAP;
    } else {
        found = e;
    }
    return found;
}

static void resolve(co_node_t *n, uint8_t tx, uint8_t i)
{
    ehss_od_pdo_t *p = params(n, tx, i);
    co_pdo_t *s = state(n, tx, i);
    uint8_t j;
    uint8_t ok = 1u;
    uint32_t abort = 0u;
    s->count = 0u;
    s->bytes = 0u;
    s->pending = 0u;
    s->sent = 0u;
    s->syncs = 0u;
    for (j = 0u; (ok != 0u) && (j < p->count) && (j < EHSS_OD_MAP_MAX); j++) {
        const ehss_od_entry_t *e = mapped(p->map[j], tx, &abort);
        if ((e == NULL) || (((uint32_t)s->bytes + e->size) > 8u)) {
            s->count = 0u;      /* (the writes refuse such a mapping; defaults are checked) */
            s->bytes = 0u;
            ok = 0u;
        } else {
            s->entry[s->count] = e;
            s->count++;
            s->bytes = (uint8_t)(s->bytes + e->size);
        }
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
    uint8_t taken = 0u;
    for (i = 0u; (taken == 0u) && (i < EHSS_OD_RPDOS); i++) {
        const ehss_od_pdo_t *p = &n->od.rpdo[i];
        co_pdo_t *s = &n->rpdo[i];
        if (((p->cob_id & COB_NOT_VALID) == 0u) && (f->id == (p->cob_id & 0x7FFu))) {
            taken = 1u;
            if (n->nmt.state != CO_NMT_OPERATIONAL) {
                /* taken, not processed */
            } else if (f->len != s->bytes) {
                co_emcy_report(n, (uint16_t)((f->len < s->bytes) ? EHSS_OD_EMCY_PDO_SHORT
                                                                   : EHSS_OD_EMCY_PDO_LONG),
                               0x10u, 0u);
            } else if (p->type <= 240u) {
                uint8_t k;
                for (k = 0u; k < 8u; k++) {
                    s->buf[k] = (k < f->len) ? f->data[k] : 0u;
                }
                s->pending = 1u;
            } else {
                apply(n, s, f->data);
            }
        }
    }
    return taken;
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
    for (i = 0u; (n->nmt.state == CO_NMT_OPERATIONAL) && (i < EHSS_OD_TPDOS); i++) {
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

/* A write of the communication parameter sub-index sub (0x1400/0x1800 + i) of p. */
static uint32_t check_comm(const ehss_od_pdo_t *p, uint8_t sub, uint32_t v)
{
    uint32_t abort = 0u;
    if (sub == 1u) {                     /* COB-ID */
        uint32_t id = v & 0x7FFu;
        if ((v & COB_EXTENDED) != 0u) {
            abort = CO_ABORT_VALUE;
        } else if ((v & COB_NOT_VALID) == 0u) {
            /* a valid identifier is a PDO's, and a valid PDO keeps its identifier */
            if ((id < 0x181u) || (id > 0x57Fu) ||
                (((p->cob_id & COB_NOT_VALID) == 0u) && (id != (p->cob_id & 0x7FFu)))) {
                abort = CO_ABORT_VALUE;
            }
        } else {
            /* marked not valid: any identifier */
        }
    } else if (sub == 2u) {              /* transmission type */
        if (!((v <= 240u) || (v == 254u) || (v == 255u))) {
            abort = CO_ABORT_VALUE;
        }
    } else {
        /* inhibit time, event timer: any value */
    }
    return abort;
}

/* A write of the mapping parameter sub-index sub (0x1600/0x1A00 + i) of p. */
static uint32_t check_map(const co_node_t *n, const ehss_od_pdo_t *p, uint8_t tx, uint8_t sub,
                          uint32_t v)
{
    uint32_t abort = 0u;
    if (n->nmt.state != CO_NMT_PRE_OPERATIONAL) {
        abort = CO_ABORT_STATE;
    } else if (((p->cob_id & COB_NOT_VALID) == 0u) || ((sub != 0u) && (p->count != 0u))) {
        /* remap only a PDO marked not valid, and sub-index 0 first: 0 while the entries
         * change */
        abort = CO_ABORT_UNSUPPORTED;
    } else if (sub == 0u) {
        if (v > EHSS_OD_MAP_MAX) {
            abort = CO_ABORT_VALUE;
        } else {
            uint32_t bits = 0u;
            uint32_t j;
            for (j = 0u; (abort == 0u) && (j < v); j++) {
                if (mapped(p->map[j], tx, &abort) != NULL) {
                    bits += p->map[j] & 0xFFu;
                }
            }
            if ((abort == 0u) && (bits > 64u)) {
                abort = CO_ABORT_MAP_LEN;
            }
        }
    } else if (v != 0u) {
        (void)mapped(v, tx, &abort);       /* sets abort if v names nothing mappable */
    } else {
        /* an unused entry */
    }
    return abort;
}

uint32_t co_pdo_check_write(co_node_t *n, const ehss_od_entry_t *e, uint32_t v)
{
    uint8_t tx = (uint8_t)((e->index >= 0x1800u) ? 1u : 0u);
    uint8_t is_map = (uint8_t)(((e->index & 0x0200u) != 0u) ? 1u : 0u);
    uint8_t i = (uint8_t)(e->index & 0x1FFu);
    uint32_t abort;
    if (i >= ((tx != 0u) ? EHSS_OD_TPDOS : EHSS_OD_RPDOS)) {
        abort = CO_ABORT_NO_OBJECT;
    } else if (is_map == 0u) {
        abort = check_comm(params(n, tx, i), e->sub, v);
    } else {
        abort = check_map(n, params(n, tx, i), tx, e->sub, v);
    }
    return abort;
}
