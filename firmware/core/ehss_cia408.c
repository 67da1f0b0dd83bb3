/*
 * ehss_cia408.c - the CiA 408 application (see ehss_cia408.h).
 */
#include "co_node.h"

/* ehss_cia408_t.fresh bits: the inputs a step needs */
#define FRESH_P1 0x01u
#define FRESH_PS 0x02u
#define FRESH_PR 0x04u
#define FRESH_POS 0x08u
#define FRESH_SENSORS (FRESH_P1 | FRESH_PS | FRESH_PR | FRESH_POS)
#define FRESH_SETPOINT 0x10u

static void status(co_node_t *n)
{
    n->od.status_word = n->app.state;
    n->od.fault_code = n->app.fault;
}

/* The outputs of a state that does not run the loop: valve command 0. */
static void outputs_off(co_node_t *n)
{
    uint8_t flags = n->app.loop.flags;
    if (n->app.fault != 0u) {
        flags = (uint8_t)(flags | EHSS_FLAG_FAULT);
    }
    n->od.valve_command = 0;
    n->od.valve_demand = n->app.loop.u_demand_q15;
    n->od.loop_flags = flags;
    n->od.dp_in_use = n->app.loop.dp_counts;
}

void ehss_cia408_init(co_node_t *n)
{
    ehss_cia408_t z = {0};
    n->app = z;
    ehss_loop_init(&n->app.loop);
    n->app.state = EHSS_CIA408_INIT;
    outputs_off(n);
    status(n);
    ehss_port_fault(0u);
}

void ehss_cia408_written(co_node_t *n, const ehss_od_entry_t *e)
{
    uint8_t bit = 0u;
    if (e->index == 0x2100u) {
        bit = (uint8_t)((e->sub == 1u) ? FRESH_P1 : (e->sub == 3u) ? FRESH_PS
                        : (e->sub == 4u) ? FRESH_PR : 0u);
    } else if (e->index == 0x6601u) {
        bit = FRESH_POS;
    } else if (e->index == 0x6600u) {
        bit = FRESH_SETPOINT;
    } else {
        bit = 0u;
    }
    n->app.fresh = (uint8_t)(n->app.fresh | bit);
}

static uint8_t is_fault_state(uint8_t s)
{
    return (uint8_t)(((s == EHSS_CIA408_FAULT_REACTION) || (s == EHSS_CIA408_FAULT_DISABLED))
                     ? 1u : 0u);
}

/* 1 if the latched fault may be reset now: its cause no longer holds. */
static uint8_t may_reset(const co_node_t *n)
{
    return (uint8_t)(((n->app.sensor_age <= EHSS_OD_TIMEOUT_PERIODS) && (n->sync.lost == 0u) &&
                      (n->hbc.lost == 0u)) ? 1u : 0u);
}

/* The state the control word asks for, within what NMT and a reset's cap allow. */
static void apply_control(co_node_t *n, uint16_t cw)
{
    uint8_t target;
    if ((cw & EHSS_CIA408_CW_D) == 0u) {
        target = EHSS_CIA408_INIT;
    } else if ((cw & EHSS_CIA408_CW_H) == 0u) {
        target = EHSS_CIA408_DISABLED;
    } else if ((cw & EHSS_CIA408_CW_M) == 0u) {
        target = EHSS_CIA408_HOLD;
    } else {
        target = EHSS_CIA408_ACTIVE;
    }
    if ((cw & EHSS_CIA408_CW_H) == 0u) {
        n->app.capped = 0u;
    }
    if (((n->app.capped != 0u) || (n->nmt.state != CO_NMT_OPERATIONAL)) &&
        (target > EHSS_CIA408_DISABLED)) {
        target = EHSS_CIA408_DISABLED;
    }
    if ((target == EHSS_CIA408_HOLD) && (n->app.state != EHSS_CIA408_HOLD)) {
        n->app.hold_counts = (n->app.state == EHSS_CIA408_ACTIVE) ? n->od.position_demand
                                                                  : n->od.position_actual;
    }
    if ((target == EHSS_CIA408_ACTIVE) && (n->app.state != EHSS_CIA408_ACTIVE)) {
        n->app.setpoint_age = 0u;
    }
    if ((target >= EHSS_CIA408_HOLD) && (n->app.state < EHSS_CIA408_HOLD)) {
        n->app.sensor_age = 0u;
    }
    n->app.state = target;
    if (target < EHSS_CIA408_HOLD) {
        outputs_off(n);
    }
    status(n);
}

void ehss_cia408_control(co_node_t *n)
{
    uint16_t cw = n->od.control_word;
    uint8_t r = (uint8_t)(((cw & EHSS_CIA408_CW_R) != 0u) ? 1u : 0u);
    uint8_t rising = (uint8_t)(((r != 0u) && (n->app.reset_bit == 0u)) ? 1u : 0u);
    n->app.reset_bit = r;
    if (is_fault_state(n->app.state) == 0u) {
        apply_control(n, cw);
    } else if ((rising != 0u) && (may_reset(n) != 0u)) {
        n->app.fault = 0u;
        n->app.capped = 1u;
        n->app.sensor_age = 0u;
        n->app.setpoint_age = 0u;
        ehss_loop_init(&n->app.loop);
        n->app.state = EHSS_CIA408_INIT;
        ehss_port_fault(0u);
        co_emcy_clear(n);
        outputs_off(n);
        apply_control(n, cw);
    } else {
        /* a fault state stays until a rising R once its cause is gone */
    }
}

void ehss_cia408_nmt_changed(co_node_t *n)
{
    ehss_cia408_control(n);
}

void ehss_cia408_fault(co_node_t *n, uint8_t code)
{
    static const uint16_t emcy[9] = {
        0u, EHSS_OD_EMCY_PRESSURE_RANGE, EHSS_OD_EMCY_POSITION_RANGE, EHSS_OD_EMCY_P1_IMPLAUSIBLE,
        EHSS_OD_EMCY_SENSOR_TIMEOUT, EHSS_OD_EMCY_SETPOINT_TIMEOUT, EHSS_OD_EMCY_SUPPLY_LOSS,
        EHSS_OD_EMCY_SYNC_TIMEOUT, EHSS_OD_EMCY_HEARTBEAT_LOST};
    static const uint8_t reg[9] = {
        0u, EHSS_OD_ERREG_PRESSURE_RANGE, EHSS_OD_ERREG_POSITION_RANGE,
        EHSS_OD_ERREG_P1_IMPLAUSIBLE, EHSS_OD_ERREG_SENSOR_TIMEOUT,
        EHSS_OD_ERREG_SETPOINT_TIMEOUT, EHSS_OD_ERREG_SUPPLY_LOSS, EHSS_OD_ERREG_SYNC_TIMEOUT,
        EHSS_OD_ERREG_HEARTBEAT_LOST};
    uint8_t c = (uint8_t)((code < 9u) ? code : 0u);
    if (c != 0u) {
        co_emcy_report(n, emcy[c], reg[c], c);
        if (n->app.fault == 0u) {       /* the first fault latches; later ones only report */
            n->app.fault = c;
            n->app.state = EHSS_CIA408_FAULT_REACTION;
            ehss_port_fault(1u);
            outputs_off(n);             /* the reaction: valve command 0 */
            n->app.state = EHSS_CIA408_FAULT_DISABLED;
            status(n);
        }
    }
}

/* The watchdog of one input: a SYNC without it while it is needed. */
static void age(co_node_t *n, uint16_t *a, uint8_t fresh, uint8_t code)
{
    if (fresh != 0u) {
        *a = 0u;
    } else {
        if (*a < 0xFFFFu) {
            (*a)++;
        }
        if (*a > EHSS_OD_TIMEOUT_PERIODS) {
            ehss_cia408_fault(n, code);
        }
    }
}

void ehss_cia408_step(co_node_t *n)
{
    ehss_cia408_t *a = &n->app;
    uint8_t sensors = (uint8_t)(((a->fresh & FRESH_SENSORS) == FRESH_SENSORS) ? 1u : 0u);
    uint8_t running = (uint8_t)(((a->state == EHSS_CIA408_HOLD) ||
                                 (a->state == EHSS_CIA408_ACTIVE)) ? 1u : 0u);
    if (running != 0u) {
        age(n, &a->sensor_age, sensors, (uint8_t)EHSS_OD_FAULT_SENSOR_TIMEOUT);
    }
    if (a->state == EHSS_CIA408_ACTIVE) {
        age(n, &a->setpoint_age, (uint8_t)(a->fresh & FRESH_SETPOINT),
            (uint8_t)EHSS_OD_FAULT_SETPOINT_TIMEOUT);
    }
    running = (uint8_t)(((a->state == EHSS_CIA408_HOLD) ||
                         (a->state == EHSS_CIA408_ACTIVE)) ? 1u : 0u);
    if ((running != 0u) && (sensors != 0u)) {
        if (n->od.pressure_supply < EHSS_OD_SUPPLY_MIN_COUNTS) {
            ehss_cia408_fault(n, (uint8_t)EHSS_OD_FAULT_SUPPLY_LOSS);
        } else {
            int32_t ref = (a->state == EHSS_CIA408_ACTIVE) ? n->od.position_setpoint
                                                           : a->hold_counts;
            int16_t u;
            a->loop.compensator_on = (uint8_t)((n->od.compensator_on != 0u) ? 1u : 0u);
            ehss_loop_set_oil_temp(&a->loop, n->od.oil_temperature);
            u = ehss_loop_step(&a->loop, ref, n->od.position_actual, n->od.pressure_a,
                               n->od.pressure_supply, n->od.pressure_tank);
            a->steps++;
            if (a->loop.fault != 0u) {
                ehss_cia408_fault(n, a->loop.fault);
            } else {
                n->od.valve_command = u;
                n->od.valve_demand = a->loop.u_demand_q15;
                n->od.loop_flags = a->loop.flags;
                n->od.dp_in_use = a->loop.dp_counts;
                n->od.position_demand = ref;
            }
        }
    }
    a->fresh = 0u;
    status(n);
}
