/*
 * ehss_task.c - the portable control task (see ehss_task.h). C99, no heap, no floating point.
 */
#include "ehss_task.h"

#if EHSS_CAN_API_VERSION != 2
#error "ehss_can.h has another API version than ehss_task.c expects: regenerate"
#endif
#if EHSS_CTRL_API_VERSION != 3
#error "ehss_ctrl.h has another API version than ehss_task.c expects: regenerate"
#endif

#if EHSS_CAN_FRAME_LEN > EHSS_FRAME_DATA_MAX
#error "ehss_can.h has frames longer than ehss_frame_t holds"
#endif

#define EHSS_TASK_MAX_FRAMES_PER_POLL 64

/* The offset of the oil temperature in the frame that carries it (ehss_can_last_input_t). */
#if EHSS_CAN_FD
#define OIL_TEMP_OFFSET_COUNTS EHSS_CAN_SENSOR_OIL_TEMP_OFFSET_COUNTS
#else
#define OIL_TEMP_OFFSET_COUNTS EHSS_CAN_POSITION_OIL_TEMP_OFFSET_COUNTS
#endif

static void send_frame(ehss_task_t *t, uint32_t id, const uint8_t *data, uint8_t len)
{
    ehss_frame_t f;
    uint8_t i;
    f.id = id;
    f.len = len;
    for (i = 0u; i < len; i++) {
        f.data[i] = data[i];
    }
    if (ehss_port_can_send(&f) == 0) {
        t->tx_ok++;
    } else {
        t->tx_failed++;
    }
}

static uint8_t next_alive(uint8_t a)
{
    return (uint8_t)((a >= EHSS_CAN_ALIVE_MAX) ? 0u : (a + 1u));
}

static void latch(ehss_task_t *t, uint8_t code)
{
    if (t->fault == 0u) {
        t->fault = code;
        ehss_port_fault(1u);
    }
}

static void send_status(ehss_task_t *t)
{
    ehss_can_status_t s;
    uint8_t buf[EHSS_CAN_FRAME_LEN];
    s.enabled = (uint8_t)(((t->have_setpoint != 0u) && (t->setpoint.enable != 0u)) ? 1u : 0u);
    s.compensator_on = (uint8_t)((t->loop.compensator_on != 0u) ? 1u : 0u);
    s.faulted = (uint8_t)((t->fault != 0u) ? 1u : 0u);
    s.fault_code = t->fault;
    s.dp_in_use = t->loop.dp_counts;
    s.loop_counter = (uint16_t)(t->steps & 0xFFFFu);
    s.rx_rejected = (uint8_t)((t->rx_rejected > 255u) ? 255u : t->rx_rejected);
    ehss_can_status_pack(buf, &s, t->tx_status_alive);
    t->tx_status_alive = next_alive(t->tx_status_alive);
    send_frame(t, EHSS_CAN_STATUS_ID, buf, (uint8_t)EHSS_CAN_STATUS_LEN);
}

static void send_command(ehss_task_t *t, int16_t u_cmd, uint8_t sensor_alive)
{
    ehss_can_command_t c;
    uint8_t buf[EHSS_CAN_FRAME_LEN];
    uint8_t flags = t->loop.flags;
    if (t->fault != 0u) {
        flags = (uint8_t)(flags | EHSS_FLAG_FAULT);
    }
    c.sensor_alive = sensor_alive;
    c.ucmd = u_cmd;
    c.udemand = t->loop.u_demand_q15;
    c.saturated = (uint8_t)(((flags & (EHSS_FLAG_P_SAT | EHSS_FLAG_COMP_SAT)) != 0u) ? 1u : 0u);
    c.fault = (uint8_t)((t->fault != 0u) ? 1u : 0u);
    c.loop_flags = flags;
    ehss_can_command_pack(buf, &c, t->tx_command_alive);
    t->tx_command_alive = next_alive(t->tx_command_alive);
    send_frame(t, EHSS_CAN_COMMAND_ID, buf, (uint8_t)EHSS_CAN_COMMAND_LEN);
}

/* The setpoint watchdog: one control period without a new setpoint. Before the first setpoint
 * the loop is simply not enabled, so nothing ages. */
static void age_setpoint(ehss_task_t *t)
{
    if ((t->have_setpoint != 0u) && (t->setpoint_age < 0xFFFFu)) {
        t->setpoint_age++;
    }
    if (t->setpoint_age > EHSS_CAN_TIMEOUT_PERIODS) {
        latch(t, (uint8_t)EHSS_TASK_FAULT_SETPOINT_TIMEOUT);
    }
}

/* The sensor watchdog: one control period without a new sensor pair (ehss_task_tick, or in
 * lockstep an accepted setpoint). It runs once a setpoint or a sensor pair came, so no first
 * pair within EHSS_CAN_TIMEOUT_PERIODS of the first setpoint is a timeout too. */
static void age_sensors(ehss_task_t *t)
{
    /* not started: nothing goes stale before the host or the plant starts */
    if ((t->have_setpoint != 0u) || (t->steps != 0u)) {
        if (t->sensor_age < 0xFFFFu) {
            t->sensor_age++;
        }
        if (t->sensor_age == (EHSS_CAN_TIMEOUT_PERIODS + 1u)) {
            latch(t, (uint8_t)EHSS_TASK_FAULT_SENSOR_TIMEOUT);
            send_command(t, 0, t->sensor_alive);
            send_status(t);
        }
    }
}

/* The oil temperature of a verified EHSS_Position (CAN FD: EHSS_Sensor) in 0.1 degC (unpack
 * keeps OilTemp in its declared range, 0..1900 counts above the offset, so the sum is
 * -400..1500). */
static int16_t oil_temp_dc(const ehss_can_last_input_t *pos)
{
    return (int16_t)((int32_t)pos->oil_temp + OIL_TEMP_OFFSET_COUNTS);
}

/* One control step on a verified sensor pair (CAN FD: sensor frame). */
static void control_step(ehss_task_t *t, const ehss_can_last_input_t *pos, uint8_t alive,
                         uint32_t t0)
{
    int16_t u = 0;
    uint32_t dt;
    t->oil_temp_dc = oil_temp_dc(pos);
    t->sensor_age = 0u;
    t->setpoint_unused = 0u;
    age_setpoint(t);
    if ((t->fault == 0u) && (t->have_setpoint != 0u) && (t->setpoint.enable != 0u)) {
        if (t->sensor.p_s < EHSS_CAN_SUPPLY_MIN_COUNTS) {
            latch(t, (uint8_t)EHSS_TASK_FAULT_SUPPLY_LOSS);  /* the loop does not run on it */
        } else {
            t->loop.compensator_on = t->setpoint.compensator_on;
            /* the compensator's constants at the oil temperature of this pair (every step:
             * a re-arm's ehss_loop_init goes back to the design's; without
             * controller.oil_temp_schedule the one set there is) */
            ehss_loop_set_oil_temp(&t->loop, t->oil_temp_dc);
            /* position_ref and position are range-checked by unpack (<= 2^25), so they fit. */
            u = ehss_loop_step(&t->loop, (int32_t)t->setpoint.position_ref,
                               (int32_t)pos->position, t->sensor.p_1, t->sensor.p_s, pos->p_r);
            if (t->loop.fault != 0u) {
                latch(t, t->loop.fault);
                u = 0;
            }
        }
    }
    t->steps++;
    send_command(t, u, alive);
    if ((t->steps % EHSS_CAN_STATUS_EVERY) == 0u) {
        send_status(t);
    }
    dt = ehss_port_micros() - t0;  /* unsigned: correct across the counter's wrap */
    if (dt > t->exec_us_max) {
        t->exec_us_max = dt;
    }
}

/* 1 if a frame that unpacked with `unpack_rc` also passes the alive-counter sequence, else 0
 * (counted as rejected). */
static uint8_t accept(ehss_task_t *t, ehss_e2e_rx_t *rx, int unpack_rc, uint8_t alive)
{
    uint8_t lost = 0u;
    uint8_t ok = 0u;
    int rc = unpack_rc;
    if (rc == EHSS_E2E_OK) {
        rc = ehss_e2e_sequence(rx, alive, &lost);
    }
    if (rc == EHSS_E2E_OK) {
        t->rx_lost += lost;
        t->rx_ok++;
        ok = 1u;
    } else {
        t->rx_rejected++;
    }
    return ok;
}

/* A verified input (a sensor pair; CAN FD: a sensor frame) with alive counter `alive`: the
 * control step on it, or in lockstep parked until the setpoint with its counter comes. 1 if a
 * step ran, else 0. */
static int input_complete(ehss_task_t *t, const ehss_can_last_input_t *p, uint8_t alive,
                          uint32_t t0)
{
    uint8_t park = 0u;
    t->sensor_age = 0u;
    if ((t->lockstep != 0u) && !((t->setpoint_unused != 0u) && (t->setpoint_alive == alive))) {
        if (t->have_pending != 0u) {
            age_setpoint(t);    /* lockstep: the parked pair's setpoint never came */
        }
        if (t->fault != (uint8_t)EHSS_TASK_FAULT_SETPOINT_TIMEOUT) {
            t->pending = *p;    /* its setpoint is still on the way */
            t->pending_alive = alive;
            t->have_pending = 1u;
            park = 1u;
        } else {
            t->have_pending = 0u;   /* the host is gone: answer at once, faulted */
        }
    }
    if (park == 0u) {
        control_step(t, p, alive, t0);
    }
    return (park == 0u) ? 1 : 0;
}

/* One received frame; 1 if it ran a control step, else 0. */
static int handle(ehss_task_t *t, const ehss_frame_t *f, uint32_t t0)
{
    uint8_t alive = 0u;
    int stepped = 0;
    int rc;
    if (f->id == EHSS_CAN_SETPOINT_ID) {
        ehss_can_setpoint_t sp;
        rc = ehss_can_setpoint_unpack(&sp, &alive, f->data, f->len);
        if (accept(t, &t->rx_setpoint, rc, alive) != 0u) {
            if (t->lockstep != 0u) {
                age_sensors(t);  /* in lockstep the host's setpoints are the control periods */
            }
            /* Enable = 0 re-arms only while sensor pairs flow: never with sensors missing */
            if ((sp.enable == 0u) && (t->sensor_age <= EHSS_CAN_TIMEOUT_PERIODS) &&
                ((t->fault != 0u) || ((t->have_setpoint != 0u) && (t->setpoint.enable != 0u)))) {
                t->fault = 0u;
                ehss_port_fault(0u);
                ehss_loop_init(&t->loop);
            }
            t->setpoint = sp;
            t->setpoint_alive = alive;
            t->setpoint_unused = 1u;
            t->have_setpoint = 1u;
            t->setpoint_age = 0u;
            if ((t->have_pending != 0u) && (t->pending_alive == alive)) {
                t->have_pending = 0u;
                control_step(t, &t->pending, alive, t0);
                stepped = 1;
            }
        }
    } else if (f->id == EHSS_CAN_SENSOR_ID) {
        ehss_can_sensor_t s;
        rc = ehss_can_sensor_unpack(&s, &alive, f->data, f->len);
        if (accept(t, &t->rx_sensor, rc, alive) != 0u) {
            t->sensor = s;
            t->sensor_alive = alive;
#if EHSS_CAN_FD
            stepped = input_complete(t, &s, alive, t0);  /* the whole input in one frame */
#else
            t->have_sensor = 1u;
#endif
        }
#if !EHSS_CAN_FD
    } else if (f->id == EHSS_CAN_POSITION_ID) {
        ehss_can_position_t p;
        rc = ehss_can_position_unpack(&p, &alive, f->data, f->len);
        if (accept(t, &t->rx_position, rc, alive) != 0u) {
            if ((t->have_sensor != 0u) && (t->sensor_alive == alive)) {
                t->have_sensor = 0u;
                stepped = input_complete(t, &p, alive, t0);
            } else {
                t->rx_unpaired++;
            }
        }
#endif
    } else {
        t->rx_ignored++;
    }
    return stepped;
}

void ehss_task_init(ehss_task_t *t, uint8_t compensator_on)
{
    ehss_task_t z = {0};
    *t = z;
    ehss_loop_init(&t->loop);
    t->loop.compensator_on = (uint8_t)((compensator_on != 0u) ? 1u : 0u);
    ehss_port_fault(0u);
}

int ehss_task_poll(ehss_task_t *t)
{
    int steps = 0;
    int n;
    uint8_t more = 1u;   /* 0 once no frame waits or the port reports a receive error */
    for (n = 0; (n < EHSS_TASK_MAX_FRAMES_PER_POLL) && (more != 0u); n++) {
        ehss_frame_t f;
        uint32_t t0 = ehss_port_micros();
        int rc = ehss_port_can_recv(&f);
        if (rc == 0) {
            more = 0u;
        } else if (rc < 0) {
            t->rx_errors++;
            more = 0u;
        } else {
            steps += handle(t, &f, t0);
        }
    }
    return steps;
}

void ehss_task_tick(ehss_task_t *t)
{
    if (t->lockstep == 0u) {
        age_sensors(t);
    }
}

uint8_t ehss_task_fault(const ehss_task_t *t)
{
    return t->fault;
}
