/*
 * co_pdo.h - RPDOs and TPDOs (CiA 301 7.2.2) with their communication (0x1400/0x1800) and
 * mapping (0x1600/0x1A00) parameters. Mappings are byte-granular objects of 8, 16 or 32 bits,
 * at most 8 bytes a PDO; a master may remap a PDO by SDO in pre-operational while its COB-ID
 * marks it not valid (bit 31), writing sub-index 0 = 0, the entries, then the count.
 *
 * RPDO: transmission type 0..240 keeps the data until the next SYNC (then written into the
 * dictionary), 254/255 writes them at once. A frame whose length differs from the mapping's
 * is not processed (EMCY 0x8210 shorter, 0x8220 longer). TPDO: type 1..240 goes out every
 * n-th SYNC, 0 at a SYNC when its data changed, 254/255 when its data changed (not within the
 * inhibit time, 100 us units) and every event timer (ms, 0: none). Only in operational.
 */
#ifndef CO_PDO_H
#define CO_PDO_H

#include <stdint.h>

#include "ehss_port.h"
#include "co_od.h"

typedef struct {
    const ehss_od_entry_t *entry[EHSS_OD_MAP_MAX];  /* the mapped entries, in frame order */
    uint8_t count;
    uint8_t bytes;              /* frame length */
    uint8_t syncs;              /* TPDO: SYNCs since it went out */
    uint8_t pending;            /* RPDO: synchronous data wait in buf for the SYNC */
    uint8_t sent;               /* TPDO: last holds what went out */
    uint8_t buf[8];
    uint8_t last[8];
    uint32_t last_us;           /* TPDO: when it went out */
    uint32_t frames;            /* frames received or sent */
} co_pdo_t;

struct co_node;

/* Resolve every PDO's mapping from the dictionary (after a reset or a change). */
void co_pdo_configure(struct co_node *n);

/* 1 if f is one of the valid RPDOs (taken), else 0. */
uint8_t co_pdo_receive(struct co_node *n, const ehss_frame_t *f);

/* SYNC: the synchronous RPDOs' data into the dictionary. */
void co_pdo_sync_rx(struct co_node *n);

/* SYNC, after the step: the synchronous TPDOs that are due. */
void co_pdo_sync_tx(struct co_node *n, uint32_t now_us);

/* The event-driven TPDOs that are due. */
void co_pdo_process(struct co_node *n, uint32_t now_us);

/* A write of a communication or mapping parameter: 0 if allowed, else the abort code
 * (v: the value's bits). */
uint32_t co_pdo_check_write(struct co_node *n, const ehss_od_entry_t *e, uint32_t v);

#endif /* CO_PDO_H */
