/*
 * ehss_port.h - what a port must provide to the ehss control task.
 *
 * The control task (ehss_task.c) is portable C99; everything that touches hardware or an
 * operating system goes through these few functions. A port implements them once per target:
 * firmware/linux (SocketCAN raw socket) and firmware/cortexm (bxCAN, SysTick) are the two
 * shipped ones. All functions are called from the control task's context only (no reentrancy
 * is required); none may block longer than one control period.
 */
#ifndef EHSS_PORT_H
#define EHSS_PORT_H

#include <stdint.h>

/* The most data bytes a frame carries (CAN FD; classic CAN carries 0..8). */
#define EHSS_FRAME_DATA_MAX 64u

/* A CAN data frame: 11-bit identifier, 0..8 data bytes (classic CAN) or one of the CAN FD
 * lengths up to 64 (a port of a CAN FD message set, EHSS_CAN_FD of ehss_can.h, sends and
 * receives FD frames). */
typedef struct {
    uint32_t id;      /* identifier, 0..0x7FF */
    uint8_t len;      /* data length, 0..64 */
    uint8_t data[64]; /* payload (EHSS_FRAME_DATA_MAX); bytes past len are unspecified */
} ehss_frame_t;

/* Queue one frame for transmission. Returns 0 when queued, negative when the transmit path is
 * full or broken (the task counts it and goes on). */
int ehss_port_can_send(const ehss_frame_t *frame);

/* Take one received frame if there is one. Returns 1 with *frame filled, 0 when none is
 * waiting, negative on a receive error. Never blocks. */
int ehss_port_can_recv(ehss_frame_t *frame);

/* Drive the fault output (a relay that de-energises the valve, a LED): 1 = fault. */
void ehss_port_fault(uint8_t on);

/* Free-running microsecond counter (wraps at 2^32); used for latency measurement only. */
uint32_t ehss_port_micros(void);

#endif /* EHSS_PORT_H */
