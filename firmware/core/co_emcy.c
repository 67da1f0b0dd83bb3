/*
 * co_emcy.c - EMCY producer, 0x1001, 0x1003 and the inhibit time 0x1015 (see co_emcy.h).
 */
#include "co_node.h"

/* 1 when no EMCY may go out: stopped, or 0x1014 bit 31 set. */
static uint8_t emcy_off(const co_node_t *n)
{
    return (uint8_t)(((n->nmt.state == CO_NMT_STOPPED)
                      || ((n->od.emcy_cob_id & 0x80000000u) != 0u)) ? 1u : 0u);
}

/* The inhibit time ends once 0x1015 x 100 us have passed since the last EMCY. */
static void end_inhibit(co_node_t *n)
{
    uint32_t since = (uint32_t)(n->now_us - n->emcy.last_us);
    if ((n->emcy.inhibiting != 0u) && (since >= ((uint32_t)n->od.emcy_inhibit_100us * 100u))) {
        n->emcy.inhibiting = 0u;
    }
}

static void transmit(co_node_t *n, const co_emcy_msg_t *m)
{
    uint8_t d[8] = {0u, 0u, 0u, 0u, 0u, 0u, 0u, 0u};
    co_le_put(d, m->code, 2u);
    d[2] = m->reg;
    d[3] = m->fault;
    if (co_node_send(n, n->od.emcy_cob_id & 0x7FFu, d, 8u) == 0) {
        n->emcy_sent++;
    }
    n->emcy.last_us = n->now_us;
    n->emcy.inhibiting = (uint8_t)((n->od.emcy_inhibit_100us != 0u) ? 1u : 0u);
}

static uint8_t same(const co_emcy_msg_t *a, const co_emcy_msg_t *b)
{
    return (uint8_t)(((a->code == b->code) && (a->reg == b->reg) && (a->fault == b->fault))
                     ? 1u : 0u);
}

/* Hold m behind the EMCYs that wait, unless it equals the newest of them or CO_EMCY_HELD
 * wait already (then it is not sent). */
static void hold(co_emcy_t *e, const co_emcy_msg_t *m)
{
    uint8_t dup = 0u;
    if (e->count != 0u) {
        dup = same(&e->held[(uint8_t)((e->first + e->count - 1u) % CO_EMCY_HELD)], m);
    }
    if ((dup == 0u) && (e->count < CO_EMCY_HELD)) {
        e->held[(uint8_t)((e->first + e->count) % CO_EMCY_HELD)] = *m;
        e->count++;
    }
}

/* Send the EMCY now, or hold it while the inhibit time runs or others wait (see co_emcy.h);
 * none in stopped or while 0x1014 marks it not valid. */
static void produce(co_node_t *n, uint16_t code, uint8_t fault)
{
    co_emcy_msg_t m;
    m.code = code;
    m.reg = n->od.error_register;
    m.fault = fault;
    end_inhibit(n);
    if (emcy_off(n) == 0u) {
        if ((n->emcy.count == 0u) && (n->emcy.inhibiting == 0u)) {
            transmit(n, &m);
        } else {
            hold(&n->emcy, &m);
        }
    }
}

void co_emcy_report(co_node_t *n, uint16_t code, uint8_t reg_bits, uint8_t fault)
{
    uint8_t i;
    n->od.error_register = (uint8_t)(n->od.error_register | 0x01u | reg_bits);
    for (i = (uint8_t)(EHSS_OD_ERROR_HISTORY - 1u); i > 0u; i--) {
        n->od.error_field[i] = n->od.error_field[i - 1u];
    }
    n->od.error_field[0] = code;
    if (n->od.error_count < EHSS_OD_ERROR_HISTORY) {
        n->od.error_count++;
    }
    produce(n, code, fault);
}

void co_emcy_clear(co_node_t *n)
{
    n->od.error_register = 0u;
    produce(n, 0u, 0u);
}

void co_emcy_clear_history(co_node_t *n)
{
    uint8_t i;
    for (i = 0u; i < EHSS_OD_ERROR_HISTORY; i++) {
        n->od.error_field[i] = 0u;
    }
    n->od.error_count = 0u;
}

void co_emcy_process(co_node_t *n)
{
    co_emcy_t *e = &n->emcy;
    uint8_t more = 1u;
    uint8_t i;
    if (emcy_off(n) != 0u) {
        e->count = 0u;
    }
    for (i = 0u; (more != 0u) && (i < CO_EMCY_HELD); i++) {
        end_inhibit(n);
        if ((e->count == 0u) || (e->inhibiting != 0u)) {
            more = 0u;
        } else {
            transmit(n, &e->held[e->first]);
            e->first = (uint8_t)((e->first + 1u) % CO_EMCY_HELD);
            e->count--;
        }
    }
}

void co_emcy_restart(co_node_t *n)
{
    n->emcy.first = 0u;
    n->emcy.count = 0u;
    n->emcy.inhibiting = 0u;
}
