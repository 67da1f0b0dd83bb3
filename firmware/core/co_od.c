/*
 * co_od.c - object dictionary access (see co_od.h).
 */
#include "co_od.h"

#if EHSS_OD_API_VERSION != 2
#error "ehss_od.h has another API version than firmware/core expects: regenerate"
#endif

const ehss_od_entry_t *co_od_find(uint16_t index, uint8_t sub, uint32_t *abort)
{
    uint32_t key = ((uint32_t)index << 8) | sub;
    uint16_t lo = 0u;
    uint16_t hi = ehss_od_entry_count;
    const ehss_od_entry_t *found = NULL;
    while ((found == NULL) && (lo < hi)) {
        uint16_t mid = (uint16_t)(lo + ((uint16_t)(hi - lo) >> 1));
        uint32_t k = ((uint32_t)ehss_od_entries[mid].index << 8) | ehss_od_entries[mid].sub;
        if (k == key) {
            found = &ehss_od_entries[mid];
        } else if (k < key) {
            lo = (uint16_t)(mid + 1u);
        } else {
            hi = mid;
        }
    }
    /* lo is where (index, sub) would be: the entries of its index, if any, are beside it */
    if (found != NULL) {
        /* found: *abort untouched */
    } else if (((lo < ehss_od_entry_count) && (ehss_od_entries[lo].index == index)) ||
               ((lo > 0u) && (ehss_od_entries[lo - 1u].index == index))) {
        *abort = CO_ABORT_NO_SUB;
    } else {
        *abort = CO_ABORT_NO_OBJECT;
    }
    return found;
}

uint8_t *co_od_bytes(ehss_od_t *od, const ehss_od_entry_t *e)
{
    return &((uint8_t *)od)[e->offset];
}

/* Numeric values are kept in their C types; these copy their object representation byte by
 * byte (character access), so no alignment or aliasing rule is touched. */
uint32_t co_od_get(const ehss_od_t *od, const ehss_od_entry_t *e)
{
    const uint8_t *p = &((const uint8_t *)od)[e->offset];
    uint32_t v = 0u;
    if (e->size == 1u) {
        v = p[0];
    } else if (e->size == 2u) {
        uint16_t v16;
        uint8_t *q = (uint8_t *)&v16;
        q[0] = p[0];
        q[1] = p[1];
        v = v16;
    } else if (e->size == 4u) {
        uint8_t *q = (uint8_t *)&v;
        q[0] = p[0];
        q[1] = p[1];
        q[2] = p[2];
        q[3] = p[3];
    } else {
        v = 0u;
    }
    return v;
}

void co_od_set(ehss_od_t *od, const ehss_od_entry_t *e, uint32_t v)
{
    uint8_t *p = &((uint8_t *)od)[e->offset];
    if (e->size == 1u) {
        p[0] = (uint8_t)(v & 0xFFu);
    } else if (e->size == 2u) {
        uint16_t v16 = (uint16_t)(v & 0xFFFFu);
        const uint8_t *q = (const uint8_t *)&v16;
        p[0] = q[0];
        p[1] = q[1];
    } else if (e->size == 4u) {
        const uint8_t *q = (const uint8_t *)&v;
        p[0] = q[0];
        p[1] = q[1];
        p[2] = q[2];
        p[3] = q[3];
    } else {
        /* strings are written through co_od_bytes */
    }
}

/* A numeric entry's bits as a signed value, sign-extended from its size. */
static int32_t as_signed(const ehss_od_entry_t *e, uint32_t v)
{
    int32_t s;
    if ((e->attr & EHSS_OD_ATTR_SIGNED) == 0u) {
        s = (v > 0x7FFFFFFFu) ? 0x7FFFFFFF : (int32_t)v;
    } else if (e->size == 1u) {
        s = (int32_t)(int8_t)(uint8_t)(v & 0xFFu);
    } else if (e->size == 2u) {
        s = (int32_t)(int16_t)(uint16_t)(v & 0xFFFFu);
    } else if (v > 0x7FFFFFFFu) {
        uint32_t above_min = v - 0x80000000u;     /* v - 2^32 = above_min + INT32_MIN */
        s = ((int32_t)above_min - 0x7FFFFFFF) - 1;
    } else {
        s = (int32_t)v;
    }
    return s;
}

uint8_t co_od_in_limits(const ehss_od_entry_t *e, uint32_t v)
{
    uint16_t i;
    uint8_t ok = 1u;
    for (i = 0u; i < ehss_od_limit_count; i++) {
        const ehss_od_limit_t *l = &ehss_od_limits[i];
        if ((l->index == e->index) && (l->sub == e->sub)) {
            int32_t s = as_signed(e, v);
            ok = (uint8_t)(((s >= l->lo) && (s <= l->hi)) ? 1u : 0u);
        }
    }
    return ok;
}

uint32_t co_le_get(const uint8_t *p, uint8_t n)
{
    uint32_t v = 0u;
    uint8_t i;
    for (i = 0u; (i < n) && (i < 4u); i++) {
        uint32_t shift = 8u * (uint32_t)i;
        v |= (uint32_t)p[i] << shift;
    }
    return v;
}

void co_le_put(uint8_t *p, uint32_t v, uint8_t n)
{
    uint8_t i;
    for (i = 0u; (i < n) && (i < 4u); i++) {
        uint32_t shift = 8u * (uint32_t)i;
        p[i] = (uint8_t)((v >> shift) & 0xFFu);
    }
}
