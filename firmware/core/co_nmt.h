/*
 * co_nmt.h - NMT slave (CiA 301 7.2.8.2): the NMT states and commands, the boot-up message
 * and the heartbeat producer (0x1017).
 */
#ifndef CO_NMT_H
#define CO_NMT_H

#include <stdint.h>

#include "ehss_port.h"

/* NMT states as the heartbeat reports them. */
#define CO_NMT_INITIALISING 0u
#define CO_NMT_STOPPED 4u
#define CO_NMT_OPERATIONAL 5u
#define CO_NMT_PRE_OPERATIONAL 127u

/* NMT command specifiers. */
#define CO_NMT_CMD_START 0x01u
#define CO_NMT_CMD_STOP 0x02u
#define CO_NMT_CMD_PRE_OPERATIONAL 0x80u
#define CO_NMT_CMD_RESET_NODE 0x81u
#define CO_NMT_CMD_RESET_COMM 0x82u

typedef struct {
    uint8_t state;          /* CO_NMT_* */
    uint32_t hb_last_us;    /* when the last heartbeat went out */
} co_nmt_t;

struct co_node;

/* Boot-up: send the boot-up message (0x700 + node ID, one byte 0) and enter pre-operational. */
void co_nmt_boot(struct co_node *n, uint32_t now_us);

/* An NMT command frame (identifier 0): act on it if it is for this node or for all. */
void co_nmt_receive(struct co_node *n, const ehss_frame_t *f, uint32_t now_us);

/* Send the heartbeat when 0x1017 ms have passed since the last (0x1017 = 0: none). */
void co_nmt_process(struct co_node *n, uint32_t now_us);

/* Change the NMT state (the services and the application are told). */
void co_nmt_enter(struct co_node *n, uint8_t state);

#endif /* CO_NMT_H */
