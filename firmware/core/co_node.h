/*
 * co_node.h - the CANopen device: the object dictionary and every service's state in one
 * struct, the frame dispatch and the timers. Portable C99, no heap, no static state (one
 * co_node_t per device); frames go out through ehss_port_can_send (ehss_port.h).
 *
 * The services, one source pair each as in CiA 301: co_nmt (NMT slave, boot-up, heartbeat
 * producer), co_hb_consumer (the master's heartbeat), co_sdo_server, co_pdo, co_sync, co_emcy;
 * the application is ehss_cia408 (the CiA 408 device state machine around the generated
 * position loop). docs/canopen.md says what of CiA 301 and 408 is implemented.
 */
#ifndef CO_NODE_H
#define CO_NODE_H

#include <stdint.h>

#include "ehss_port.h"
#include "ehss_ctrl.h"
#include "ehss_od.h"
#include "co_od.h"
#include "co_nmt.h"
#include "co_hb_consumer.h"
#include "co_sdo_server.h"
#include "co_pdo.h"
#include "co_sync.h"
#include "co_emcy.h"
#include "ehss_cia408.h"

typedef struct co_node {
    ehss_od_t od;                   /* the object dictionary's values */
    co_nmt_t nmt;
    co_hb_consumer_t hbc;
    co_sdo_server_t sdo;
    co_pdo_t rpdo[EHSS_OD_RPDOS];
    co_pdo_t tpdo[EHSS_OD_TPDOS];
    co_sync_t sync;
    co_emcy_t emcy;
    ehss_cia408_t app;
    uint32_t now_us;                /* the time given to the call being served */
    uint32_t tx_ok;                 /* frames queued */
    uint32_t tx_failed;             /* ehss_port_can_send() refused */
    uint32_t rx_frames;             /* frames received */
    uint32_t rx_ignored;            /* frames for no service of this node */
    uint32_t emcy_sent;
} co_node_t;

/* Power-on: every value its boot value, the boot-up message, pre-operational. */
void co_node_init(co_node_t *n, uint32_t now_us);

/* One received frame (any identifier). */
void co_node_receive(co_node_t *n, const ehss_frame_t *f, uint32_t now_us);

/* The timers: heartbeat producer and consumer, SYNC watchdog, SDO timeout, event TPDOs, the
 * EMCYs held for their inhibit time. Call it often (every millisecond or every received
 * frame): a held EMCY goes out at the first call after its inhibit time. */
void co_node_process(co_node_t *n, uint32_t now_us);

/* The state of the NMT slave (CO_NMT_*) and of the CiA 408 device (EHSS_CIA408_*). */
uint8_t co_node_nmt_state(const co_node_t *n);

/* NMT reset node (all = 1: every value) or reset communication (all = 0: 0x1000..0x1FFF). */
void co_node_reset(co_node_t *n, uint8_t all, uint32_t now_us);

/* Send a frame: 0 when queued (counted), else negative. */
int co_node_send(co_node_t *n, uint32_t id, const uint8_t *data, uint8_t len);

/* An SDO download of len bytes into e (access, length, limits and each service's rules
 * checked): 0 when written, else the abort code. */
uint32_t co_node_write(co_node_t *n, const ehss_od_entry_t *e, const uint8_t *data, uint32_t len);

#endif /* CO_NODE_H */
