/*
 * plant_rx.c - the native plant's receiving side (see plant_rx.h).
 */
#include "plant_rx.h"

#include <stddef.h>

#include "ehss_can.h"
#include "plant_time.h"

ehss_linux_can_t plant_bus;
uint32_t ring_dropped;

static frame_t ring[PLANT_RING];
static uint32_t ring_head;   /* written by the receive thread */
static uint32_t ring_tail;   /* written by the loop */
static int rx_end;           /* the receive thread saw the end of input or an error */

int plant_recv(frame_t *f, int timeout_ms)
{
    for (;;) {
        int rc = ehss_linux_can_wait(&plant_bus, timeout_ms);
        if (rc <= 0) {
            return rc;
        }
        rc = ehss_linux_can_read(&plant_bus, &f->id, &f->len, f->data);
        if (rc < 0) {
            return -1;
        }
        if (rc > 0) {
            f->t_ns = plant_now_ns();
            return 1;
        }
        /* a partial record, EAGAIN/EINTR or a skipped error/remote frame: wait again */
    }
}

void *plant_rx_thread(void *arg)
{
    frame_t f;
    (void)arg;
    while (!plant_stop) {
        int rc = plant_recv(&f, 100);
        if (rc < 0) {
            __atomic_store_n(&rx_end, 1, __ATOMIC_RELEASE);
            break;
        }
        if (rc > 0 && (f.id == EHSS_CAN_COMMAND_ID)) {
            uint32_t head = __atomic_load_n(&ring_head, __ATOMIC_RELAXED);
            uint32_t tail = __atomic_load_n(&ring_tail, __ATOMIC_ACQUIRE);
            if (head - tail >= PLANT_RING) {
                ring_dropped++;
                continue;
            }
            ring[head & (PLANT_RING - 1u)] = f;
            __atomic_store_n(&ring_head, head + 1u, __ATOMIC_RELEASE);
        }
    }
    return NULL;
}

int plant_rx_ended(void)
{
    return __atomic_load_n(&rx_end, __ATOMIC_ACQUIRE);
}

void plant_ring_drain(void (*take)(const frame_t *f))
{
    uint32_t tail = __atomic_load_n(&ring_tail, __ATOMIC_RELAXED);
    uint32_t head = __atomic_load_n(&ring_head, __ATOMIC_ACQUIRE);
    while (tail != head) {
        take(&ring[tail & (PLANT_RING - 1u)]);
        tail++;
    }
    __atomic_store_n(&ring_tail, tail, __ATOMIC_RELEASE);
}
