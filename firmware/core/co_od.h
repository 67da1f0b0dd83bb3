/*
 * co_od.h - access to the generated object dictionary (ehss_od.h): find an entry, read and
 * write its value, the SDO abort codes of CiA 301. Portable C99, no heap.
 */
#ifndef CO_OD_H
#define CO_OD_H

#include <stddef.h>
#include <stdint.h>

#include "ehss_od.h"

/* SDO abort codes (CiA 301, table 22). */
#define CO_ABORT_TOGGLE 0x05030000u      /* toggle bit not alternated */
#define CO_ABORT_TIMEOUT 0x05040000u     /* SDO protocol timed out */
#define CO_ABORT_COMMAND 0x05040001u     /* command specifier not valid or unknown */
#define CO_ABORT_UNSUPPORTED 0x06010000u /* unsupported access to an object */
#define CO_ABORT_WRITE_ONLY 0x06010001u  /* attempt to read a write-only object */
#define CO_ABORT_READ_ONLY 0x06010002u   /* attempt to write a read-only object */
#define CO_ABORT_NO_OBJECT 0x06020000u   /* object does not exist */
#define CO_ABORT_NO_MAP 0x06040041u      /* object cannot be mapped to the PDO */
#define CO_ABORT_MAP_LEN 0x06040042u     /* mapped objects would exceed the PDO length */
#define CO_ABORT_TYPE_LEN 0x06070010u    /* data type / length does not match */
#define CO_ABORT_LEN_HIGH 0x06070012u    /* length of service parameter too high */
#define CO_ABORT_NO_SUB 0x06090011u      /* sub-index does not exist */
#define CO_ABORT_VALUE 0x06090030u       /* invalid value for parameter */
#define CO_ABORT_STATE 0x08000022u       /* not possible in the present device state */

/* The entry (index, sub), or NULL with *abort = CO_ABORT_NO_OBJECT (no such index) or
 * CO_ABORT_NO_SUB (the index exists, not the sub-index). Binary search of the sorted table. */
const ehss_od_entry_t *co_od_find(uint16_t index, uint8_t sub, uint32_t *abort);

/* The value of a numeric entry (size 1, 2 or 4) as its bits in a uint32_t (a signed value's
 * two's complement bits, not sign-extended). */
uint32_t co_od_get(const ehss_od_t *od, const ehss_od_entry_t *e);

/* Store the low size bytes of v into a numeric entry. */
void co_od_set(ehss_od_t *od, const ehss_od_entry_t *e, uint32_t v);

/* The storage of an entry (its size bytes). */
uint8_t *co_od_bytes(ehss_od_t *od, const ehss_od_entry_t *e);

/* 1 if v (a numeric entry's bits) is within the entry's limits (ehss_od_limits; none: any
 * value), else 0. */
uint8_t co_od_in_limits(const ehss_od_entry_t *e, uint32_t v);

/* Little-endian bytes <-> uint32_t (n = 1..4). */
uint32_t co_le_get(const uint8_t *p, uint8_t n);
void co_le_put(uint8_t *p, uint32_t v, uint8_t n);

#endif /* CO_OD_H */
