/*
 * co_sdo_server.h - SDO server (CiA 301 7.2.4): expedited and segmented upload and download
 * of every entry with its access rights, the standard abort codes; block transfer is answered
 * with CO_ABORT_COMMAND. Requests on 0x600 + node ID (8 bytes), responses on 0x580 + node ID.
 * A segmented transfer idle for EHSS_OD_SDO_TIMEOUT_MS is aborted (CO_ABORT_TIMEOUT).
 */
#ifndef CO_SDO_SERVER_H
#define CO_SDO_SERVER_H

#include <stdint.h>

#include "ehss_port.h"
#include "co_od.h"

#define CO_SDO_IDLE 0u
#define CO_SDO_DOWNLOAD 1u
#define CO_SDO_UPLOAD 2u

typedef struct {
    uint8_t state;                   /* CO_SDO_* */
    uint8_t toggle;                  /* the toggle bit the next segment must carry */
    uint16_t index;
    uint8_t sub;
    const ehss_od_entry_t *entry;
    uint32_t size;                   /* bytes of the whole transfer */
    uint32_t done;                   /* bytes moved so far */
    uint8_t buf[EHSS_OD_STR_MAX];    /* the data of a segmented transfer */
    uint32_t last_us;
    uint32_t aborts;                 /* aborts sent */
} co_sdo_server_t;

struct co_node;

/* A request frame on 0x600 + node ID. */
void co_sdo_server_receive(struct co_node *n, const ehss_frame_t *f, uint32_t now_us);

/* Abort a segmented transfer that stalled. */
void co_sdo_server_process(struct co_node *n, uint32_t now_us);

#endif /* CO_SDO_SERVER_H */
