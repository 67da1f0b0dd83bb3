/*
 * co_sdo_server.c - SDO server (see co_sdo_server.h).
 */
#include "co_node.h"

#define SDO_TX_ID (0x580u + EHSS_OD_NODE_ID)

static void reply(co_node_t *n, const uint8_t *d)
{
    (void)co_node_send(n, SDO_TX_ID, d, 8u);
}

static void head(uint8_t *d, uint8_t cmd, uint16_t index, uint8_t sub)
{
    uint8_t i;
    d[0] = cmd;
    d[1] = (uint8_t)(index & 0xFFu);
    d[2] = (uint8_t)(index >> 8);
    d[3] = sub;
    for (i = 4u; i < 8u; i++) {
        d[i] = 0u;
    }
}

static void abort_transfer(co_node_t *n, uint16_t index, uint8_t sub, uint32_t code)
{
    uint8_t d[8];
    head(d, 0x80u, index, sub);
    co_le_put(&d[4], code, 4u);
    reply(n, d);
    n->sdo.state = CO_SDO_IDLE;
    n->sdo.aborts++;
}

/* The bytes an upload of e sends: a string's up to its first NUL (a const one all of it). */
static uint32_t upload_size(co_node_t *n, const ehss_od_entry_t *e)
{
    uint32_t len = e->size;
    if (((e->attr & EHSS_OD_ATTR_STR) != 0u) && ((e->attr & EHSS_OD_ATTR_W) != 0u)) {
        const uint8_t *p = co_od_bytes(&n->od, e);
        len = 0u;
        while ((len < e->size) && (p[len] != 0u)) {
            len++;
        }
    }
    return len;
}

static void initiate_download(co_node_t *n, const uint8_t *d, uint16_t index, uint8_t sub)
{
    uint32_t abort = 0u;
    const ehss_od_entry_t *e = co_od_find(index, sub, &abort);
    if (e == NULL) {
        /* abort: no such object or sub-index (co_od_find) */
    } else if ((e->attr & EHSS_OD_ATTR_W) == 0u) {
        abort = CO_ABORT_READ_ONLY;
    } else if ((d[0] & 0x02u) != 0u) {                  /* expedited */
        uint32_t len = ((d[0] & 0x01u) != 0u) ? (4u - ((uint32_t)(d[0] >> 2) & 3u)) : e->size;
        abort = co_node_write(n, e, &d[4], len);
    } else if ((d[0] & 0x01u) == 0u) {                  /* segmented: the size must be indicated */
        abort = CO_ABORT_COMMAND;
    } else {
        uint32_t size = co_le_get(&d[4], 4u);
        if (size > e->size) {                           /* ... and fit */
            abort = CO_ABORT_LEN_HIGH;
        } else if (((e->attr & EHSS_OD_ATTR_STR) == 0u) && (size != e->size)) {
            abort = CO_ABORT_TYPE_LEN;
        } else {
            n->sdo.state = CO_SDO_DOWNLOAD;
            n->sdo.index = index;
            n->sdo.sub = sub;
            n->sdo.entry = e;
            n->sdo.size = size;
            n->sdo.done = 0u;
            n->sdo.toggle = 0u;
        }
    }
    if (abort != 0u) {
        abort_transfer(n, index, sub, abort);
    } else {
        uint8_t r[8];
        head(r, 0x60u, index, sub);
        reply(n, r);
    }
}

static void download_segment(co_node_t *n, const uint8_t *d)
{
    uint32_t len = 7u - (((uint32_t)d[0] >> 1) & 7u);
    uint32_t abort = 0u;
    if (n->sdo.state != CO_SDO_DOWNLOAD) {
        abort = CO_ABORT_COMMAND;
    } else if (((d[0] >> 4) & 1u) != n->sdo.toggle) {
        abort = CO_ABORT_TOGGLE;
    } else if ((n->sdo.done + len) > n->sdo.size) {
        abort = CO_ABORT_LEN_HIGH;
    } else {
        uint32_t i;
        for (i = 0u; i < len; i++) {
            n->sdo.buf[n->sdo.done + i] = d[1u + i];
        }
        n->sdo.done += len;
        if ((d[0] & 0x01u) == 0u) {
            /* more segments follow */
        } else if (n->sdo.done != n->sdo.size) {        /* the last segment, short */
            abort = CO_ABORT_TYPE_LEN;
        } else {                                        /* the last segment */
            abort = co_node_write(n, n->sdo.entry, n->sdo.buf, n->sdo.size);
            n->sdo.state = CO_SDO_IDLE;
        }
    }
    if (abort != 0u) {
        abort_transfer(n, n->sdo.index, n->sdo.sub, abort);
    } else {
        uint8_t r[8];
        head(r, (uint8_t)(0x20u | ((uint32_t)n->sdo.toggle << 4)), 0u, 0u);
        n->sdo.toggle ^= 1u;
        reply(n, r);
    }
}

static void initiate_upload(co_node_t *n, uint16_t index, uint8_t sub)
{
    uint32_t abort = 0u;
    const ehss_od_entry_t *e = co_od_find(index, sub, &abort);
    uint8_t r[8];
    if (e == NULL) {
        /* abort: no such object or sub-index (co_od_find) */
    } else if ((e->attr & EHSS_OD_ATTR_R) == 0u) {
        abort = CO_ABORT_WRITE_ONLY;
    } else if ((e->attr & EHSS_OD_ATTR_STR) == 0u) {    /* a number: expedited */
        head(r, (uint8_t)(0x43u | ((4u - e->size) << 2)), index, sub);
        co_le_put(&r[4], co_od_get(&n->od, e), e->size);
    } else {
        uint32_t len = upload_size(n, e);
        const uint8_t *p = co_od_bytes(&n->od, e);
        uint32_t i;
        if ((len >= 1u) && (len <= 4u)) {               /* a short string: expedited */
            head(r, (uint8_t)(0x43u | ((4u - len) << 2)), index, sub);
            for (i = 0u; i < len; i++) {
                r[4u + i] = p[i];
            }
        } else {                                        /* segmented, from a snapshot */
            for (i = 0u; i < len; i++) {
                n->sdo.buf[i] = p[i];
            }
            n->sdo.state = CO_SDO_UPLOAD;
            n->sdo.index = index;
            n->sdo.sub = sub;
            n->sdo.entry = e;
            n->sdo.size = len;
            n->sdo.done = 0u;
            n->sdo.toggle = 0u;
            head(r, 0x41u, index, sub);
            co_le_put(&r[4], len, 4u);
        }
    }
    if (abort != 0u) {
        abort_transfer(n, index, sub, abort);
    } else {
        reply(n, r);
    }
}

static void upload_segment(co_node_t *n, const uint8_t *d)
{
    if (n->sdo.state != CO_SDO_UPLOAD) {
        abort_transfer(n, n->sdo.index, n->sdo.sub, CO_ABORT_COMMAND);
    } else if (((d[0] >> 4) & 1u) != n->sdo.toggle) {
        abort_transfer(n, n->sdo.index, n->sdo.sub, CO_ABORT_TOGGLE);
    } else {
        uint8_t r[8];
        uint32_t left = n->sdo.size - n->sdo.done;
        uint32_t len = (left > 7u) ? 7u : left;
        uint8_t last = (uint8_t)((left <= 7u) ? 1u : 0u);
        uint32_t i;
        r[0] = (uint8_t)(((uint32_t)n->sdo.toggle << 4) | ((7u - len) << 1) | last);
        for (i = 0u; i < 7u; i++) {
            uint32_t at = n->sdo.done + i;      /* below done + len exactly while at < size */
            r[1u + i] = (at < n->sdo.size) ? n->sdo.buf[at] : 0u;
        }
        n->sdo.done += len;
        n->sdo.toggle ^= 1u;
        if (last != 0u) {
            n->sdo.state = CO_SDO_IDLE;
        }
        reply(n, r);
    }
}

void co_sdo_server_receive(co_node_t *n, const ehss_frame_t *f, uint32_t now_us)
{
    const uint8_t *d = f->data;
    uint16_t index = (uint16_t)(d[1] | ((uint16_t)d[2] << 8));
    uint8_t sub = d[3];
    /* served in pre-operational and operational; CiA 301: SDO frames are 8 bytes (a shorter
     * one has no index to abort with) */
    if (((n->nmt.state == CO_NMT_PRE_OPERATIONAL) || (n->nmt.state == CO_NMT_OPERATIONAL)) &&
        (f->len == 8u)) {
        n->sdo.last_us = now_us;
        switch (d[0] >> 5) {
        case 0u:
            download_segment(n, d);
            break;
        case 1u:
            initiate_download(n, d, index, sub);
            break;
        case 2u:
            initiate_upload(n, index, sub);
            break;
        case 3u:
            upload_segment(n, d);
            break;
        case 4u:
            n->sdo.state = CO_SDO_IDLE;     /* the client aborted: no answer */
            break;
        default:
            abort_transfer(n, index, sub, CO_ABORT_COMMAND);   /* block transfer and the rest */
            break;
        }
    }
}

void co_sdo_server_process(co_node_t *n, uint32_t now_us)
{
    if ((n->sdo.state != CO_SDO_IDLE) &&
        ((uint32_t)(now_us - n->sdo.last_us) > (EHSS_OD_SDO_TIMEOUT_MS * 1000u))) {
        abort_transfer(n, n->sdo.index, n->sdo.sub, CO_ABORT_TIMEOUT);
    }
}
