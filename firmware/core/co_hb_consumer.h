/*
 * co_hb_consumer.h - heartbeat consumer (CiA 301 7.2.8.3.2.2): monitors the master's heartbeat
 * as 0x1016 sub 1 names it (node ID in bits 16..23, time in ms in bits 0..15). Monitoring
 * starts with the first heartbeat heard; one missing for the time is a fault (EMCY 0x8130).
 */
#ifndef CO_HB_CONSUMER_H
#define CO_HB_CONSUMER_H

#include <stdint.h>

#include "ehss_port.h"

typedef struct {
    uint8_t active;         /* a heartbeat was heard since the (re)start */
    uint8_t lost;           /* the loss was reported; cleared by the next heartbeat */
    uint8_t state;          /* the master's last reported NMT state */
    uint32_t last_us;       /* when it was heard */
} co_hb_consumer_t;

struct co_node;

/* Forget the monitored node (0x1016 written, NMT reset). */
void co_hb_consumer_restart(struct co_node *n);

/* 1 if f is the monitored node's heartbeat (taken), else 0. */
uint8_t co_hb_consumer_receive(struct co_node *n, const ehss_frame_t *f, uint32_t now_us);

/* Report a heartbeat missing longer than its time. */
void co_hb_consumer_process(struct co_node *n, uint32_t now_us);

#endif /* CO_HB_CONSUMER_H */
