/*
 * ehss_port_shim.c - in-memory port (see ehss_port_shim.h). Single-threaded use only.
 */
#include "ehss_port_shim.h"

typedef struct {
    ehss_frame_t f[EHSS_SHIM_QUEUE];
    uint32_t head;  /* next to take */
    uint32_t count;
} queue_t;

static queue_t rxq;
static queue_t txq;
static uint32_t now_us;
static uint8_t fault_out;

static int put(queue_t *q, uint32_t id, uint8_t len, const uint8_t *data)
{
    ehss_frame_t *f;
    uint8_t i;
    if (q->count >= EHSS_SHIM_QUEUE || len > EHSS_FRAME_DATA_MAX) {
        return -1;
    }
    f = &q->f[(q->head + q->count) % EHSS_SHIM_QUEUE];
    f->id = id;
    f->len = len;
    for (i = 0u; i < EHSS_FRAME_DATA_MAX; i++) {
        f->data[i] = i < len ? data[i] : 0u;
    }
    q->count++;
    return 0;
}

static int take(queue_t *q, ehss_frame_t *out)
{
    if (q->count == 0u) {
        return 0;
    }
    *out = q->f[q->head];
    q->head = (q->head + 1u) % EHSS_SHIM_QUEUE;
    q->count--;
    return 1;
}

int ehss_shim_push_rx(uint32_t id, uint8_t len, const uint8_t *data)
{
    return put(&rxq, id, len, data);
}

int ehss_shim_pop_tx(uint32_t *id, uint8_t *len, uint8_t *data)
{
    ehss_frame_t f;
    uint8_t i;
    if (!take(&txq, &f)) {
        return 0;
    }
    *id = f.id;
    *len = f.len;
    for (i = 0u; i < f.len; i++) {
        data[i] = f.data[i];
    }
    return 1;
}

void ehss_shim_set_micros(uint32_t us)
{
    now_us = us;
}

uint8_t ehss_shim_fault_output(void)
{
    return fault_out;
}

void ehss_shim_reset(void)
{
    rxq.head = rxq.count = 0u;
    txq.head = txq.count = 0u;
}

int ehss_port_can_send(const ehss_frame_t *frame)
{
    return put(&txq, frame->id, frame->len, frame->data) == 0 ? 0 : -1;
}

int ehss_port_can_recv(ehss_frame_t *frame)
{
    return take(&rxq, frame);
}

void ehss_port_fault(uint8_t on)
{
    fault_out = on;
}

uint32_t ehss_port_micros(void)
{
    return now_us;
}
