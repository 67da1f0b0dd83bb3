/*
 * co_node_shim.h - what the Python node binds of the CANopen device (co_node.h) over the
 * in-memory port (ehss_port_shim.h). The block below is read by cffi only (API mode: its
 * "...;" lets the compiler complete co_node_t from co_node.h); C compilers skip it.
 */
#ifndef CO_NODE_SHIM_H
#define CO_NODE_SHIM_H

#include "co_node.h"
#include "ehss_port_shim.h"

#if 0
/* cffi-begin */
typedef struct { uint32_t id; uint8_t len; uint8_t data[64]; } ehss_frame_t;
typedef struct co_node {
    ehss_od_t od;
    ehss_cia408_t app;
    uint32_t tx_ok;
    uint32_t tx_failed;
    uint32_t rx_frames;
    uint32_t rx_ignored;
    uint32_t emcy_sent;
    ...;
} co_node_t;
void co_node_init(co_node_t *n, uint32_t now_us);
void co_node_receive(co_node_t *n, const ehss_frame_t *f, uint32_t now_us);
void co_node_process(co_node_t *n, uint32_t now_us);
uint8_t co_node_nmt_state(const co_node_t *n);
/* cffi-end */
#endif

#endif /* CO_NODE_SHIM_H */
