/*
 * co_sync.h - SYNC consumer (CiA 301 7.2.5): each SYNC (COB-ID 0x1005, 0 or 1 data byte) is
 * one control step of the application and the moment of the synchronous PDOs. With 0x1006
 * (communication cycle period, us) non-zero, no SYNC for EHSS_OD_TIMEOUT_PERIODS cycles once
 * one came is a fault (EMCY 0x8100).
 */
#ifndef CO_SYNC_H
#define CO_SYNC_H

#include <stdint.h>

#include "ehss_port.h"

typedef struct {
    uint8_t seen;           /* a SYNC came since the last reset or NMT start */
    uint8_t lost;           /* the loss was reported; cleared by the next SYNC */
    uint32_t last_us;
    uint32_t count;         /* SYNCs received */
} co_sync_t;

struct co_node;

/* 1 if f is a SYNC (taken: the synchronous PDOs and the step run), else 0. */
uint8_t co_sync_receive(struct co_node *n, const ehss_frame_t *f, uint32_t now_us);

/* The SYNC watchdog. */
void co_sync_process(struct co_node *n, uint32_t now_us);

#endif /* CO_SYNC_H */
