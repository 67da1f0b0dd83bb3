/*
 * plant_protocol.c - the plant's side of the CAN protocol and its model (see
 * plant_protocol.h): the generated pack/unpack (ehss_can.c) around the inner loop (plant_core.c).
 */
#include "plant_protocol.h"

#include <math.h>

#include "ehss_can.h"
#include "plant_faults.h"
#include "plant_params.h"


const char *const plant_reject_names[RJ_COUNT] = {"length", "crc", "counter", "sequence",
                                                  "range", "unknown_id"};
plant_counts_t plant_count = {.failsafe_since = -1};
double plant_state[EHSS_PLANT_NSTATE];
uint8_t plant_alive;
static ehss_e2e_rx_t cmd_rx;
static ehss_e2e_rx_t mirror_rx[2];   /* the controller's view of the pairs (PairCheck) */
static uint8_t last_pair[2][EHSS_CAN_FRAME_LEN];   /* the pair last sent, as sent (stale-frame;
                                                * CAN FD: the one sensor frame in [0]) */
static uint8_t last_sensor_len;
static int have_last_pair;
static uint8_t last_alive;        /* its alive counter (repeated-counter) */
static double u_held;
static uint32_t missing;          /* periods in a row without a valid command */
static int failsafe;

/* counts = clamp(round(value / lsb), 0, max) with Python's round (half to even, the default
 * rounding mode of nearbyint): ehss.hil.sim.sensors.quantise. */
static double quantise(double value, double lsb, double max_counts)
{
    double r = nearbyint(value / lsb);
    if (!(r >= 0.0)) {
        return 0.0;       /* also NaN */
    }
    return r > max_counts ? max_counts : r;
}

/* The frame that carries the position (CAN FD: the one sensor frame) and its OilTemp offset. */
#if EHSS_CAN_FD
#define OIL_TEMP_OFFSET_COUNTS EHSS_CAN_SENSOR_OIL_TEMP_OFFSET_COUNTS
#else
#define OIL_TEMP_OFFSET_COUNTS EHSS_CAN_POSITION_OIL_TEMP_OFFSET_COUNTS
#endif

/* The raw EHSS_Position.OilTemp (CAN FD: EHSS_Sensor.OilTemp) of temp_c (degC): its
 * deci-degrees (the signal's 0.1 degC counts) rounded half to even, less the signal's offset,
 * saturated to 0..65535 (pack then saturates to the declared range):
 * ehss.codegen.dbc.oil_temp_raw. */
static uint16_t oil_temp_raw(double temp_c)
{
    double r = nearbyint(temp_c * 10.0) - (double)OIL_TEMP_OFFSET_COUNTS;
    if (!(r >= 0.0)) {
        return 0u;        /* also NaN */
    }
    return r > 65535.0 ? (uint16_t)65535u : (uint16_t)r;
}

/* beta ln(m / V), floored at 0: ehss.hil.sim.plant.Plant.pressures. */
static double chamber(double m, double vol, double beta)
{
    return m > vol ? beta * log(m / vol) : 0.0;
}

static void send_frame(uint32_t id, const uint8_t *buf, uint8_t len)
{
    if (ehss_linux_can_send(&plant_bus, id, len, buf) == 0) {
        plant_count.frames_sent++;
    } else {
        plant_count.tx_failed++;
    }
}

/* P_S one above its declared maximum (the raw field of the parameter file's PS_START_BIT and
 * PS_BITS), CRC valid again: ehss.hil.native.plant_faults.out_of_range_sensor. */
static void out_of_range(uint8_t *buf)
{
    unsigned start = (unsigned)ehss_pf[EHSS_PF_PS_START_BIT];
    unsigned bits = (unsigned)ehss_pf[EHSS_PF_PS_BITS];
    uint32_t raw = (uint32_t)ehss_pf[EHSS_PF_P_MAX_COUNTS] + 1u;
    unsigned i;
    for (i = 0u; i < bits; i++) {      /* bit by bit: the field may cross the 8th byte (FD) */
        unsigned b = start + i;
        uint8_t m = (uint8_t)(1u << (b & 7u));
        buf[b >> 3] = (uint8_t)(((raw >> i) & 1u) ? (buf[b >> 3] | m) : (buf[b >> 3] & ~m));
    }
#if EHSS_CAN_FD
    {
        uint16_t crc = ehss_e2e_crc(EHSS_CAN_SENSOR_DATA_ID, buf, (uint8_t)EHSS_CAN_SENSOR_LEN);
        buf[0] = (uint8_t)(crc & 0xFFu);
        buf[1] = (uint8_t)(crc >> 8);
    }
#else
    buf[0] = ehss_e2e_crc(EHSS_CAN_SENSOR_DATA_ID, buf, 8u);
#endif
}

/* The length of a short-frame of n bytes: one byte less, on CAN FD the next shorter FD
 * length (ehss.hil.native.plant_faults.short_length). */
static uint8_t short_length(uint8_t n)
{
#if EHSS_CAN_FD
    static const uint8_t lengths[] = {8u, 12u, 16u, 20u, 24u, 32u, 48u, 64u};
    unsigned i = 0u;
    while ((i + 1u) < sizeof lengths && lengths[i + 1u] < n) {
        i++;
    }
    return lengths[i];
#else
    return (uint8_t)(n - 1u);
#endif
}

/* The controller's check of a pair: each frame unpacked and sequence-checked on the mirror's
 * receive state, both with the same counter. */
static int controller_answers(const uint8_t *sensor, uint8_t sensor_len, const uint8_t *position)
{
    ehss_can_sensor_t s;
    uint8_t a_s = 0u, lost = 0u;
    int ok_s = ehss_can_sensor_unpack(&s, &a_s, sensor, sensor_len) == EHSS_E2E_OK
        && ehss_e2e_sequence(&mirror_rx[0], a_s, &lost) == EHSS_E2E_OK;
#if EHSS_CAN_FD
    (void)position;     /* CAN FD: the sensor frame is the whole input */
    return ok_s;
#else
    ehss_can_position_t p;
    uint8_t a_p = 0u;
    int ok_p = ehss_can_position_unpack(&p, &a_p, position, 8u) == EHSS_E2E_OK
        && ehss_e2e_sequence(&mirror_rx[1], a_p, &lost) == EHSS_E2E_OK;
    return ok_s && ok_p && a_s == a_p;
#endif
}

int plant_send_pair(uint32_t lo, uint32_t k)
{
    const double *pf = ehss_pf;
    const double *k_ = pf + EHSS_PF_PARAMS;
    const double *state = plant_state;
    int64_t stall = plant_faults_since(PF_SENSOR_STALL);
    int64_t p1_high = plant_faults_since(PF_P1_HIGH);
    unsigned kinds = plant_faults_at(lo, k);
    int kind;
    if (stall >= 0 && (int64_t)k >= stall) {
        if ((int64_t)k == stall) {
            plant_faults_applied(PF_SENSOR_STALL, k);
        }
        return 0;
    }
    if (!((kinds & (1u << PF_STALE_FRAME)) && have_last_pair)) {
        double y = state[ST_Y];
        double v1 = k_[K_VH] + k_[K_A1] * y;
        double v2 = k_[K_VH] + k_[K_A2] * (k_[K_STROKE] - y);
        double plsb = pf[EHSS_PF_P_LSB_PA], pmax = pf[EHSS_PF_P_MAX_COUNTS];
        uint8_t a = (kinds & (1u << PF_REPEATED_COUNTER)) ? last_alive : plant_alive;
        ehss_can_sensor_t s;
        ehss_can_last_input_t *pp;   /* where the position goes: EHSS_Position (FD: s) */
#if EHSS_CAN_FD
        pp = &s;
#else
        ehss_can_position_t p;
        pp = &p;
#endif
        s.p_1 = (uint16_t)quantise(chamber(state[ST_M1], v1, k_[K_BETA]), plsb, pmax);
        s.p_2 = (uint16_t)quantise(chamber(state[ST_M2], v2, k_[K_BETA]), plsb, pmax);
        s.p_s = (uint16_t)quantise(k_[K_P_S], plsb, pmax);
        if (p1_high >= 0 && (int64_t)k >= p1_high) {
            s.p_1 = (uint16_t)pmax;  /* the sensor failed high: full scale from then on */
            if ((int64_t)k == p1_high) {
                plant_faults_applied(PF_P1_HIGH, k);
            }
        }
        /* the member is 16 or 32 bits as the config's position range needs; quantise keeps
         * the value within that range, so the narrowing never changes it */
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wconversion"
        pp->position = (uint32_t)quantise(y, pf[EHSS_PF_X_LSB_M], pf[EHSS_PF_X_MAX_COUNTS]);
#pragma GCC diagnostic pop
        pp->p_r = (uint16_t)quantise(k_[K_P_R], plsb, pmax);
        pp->oil_temp = oil_temp_raw(state[ST_TEMP_C]);
        ehss_can_sensor_pack(last_pair[0], &s, a);
#if !EHSS_CAN_FD
        ehss_can_position_pack(last_pair[1], &p, a);
#endif
        last_sensor_len = (uint8_t)EHSS_CAN_SENSOR_LEN;
        if (kinds & (1u << PF_OUT_OF_RANGE)) {
            out_of_range(last_pair[0]);
        }
        if (kinds & (1u << PF_BAD_CRC)) {
            last_pair[0][0] ^= 0xFFu;
        }
        if (kinds & (1u << PF_SHORT_FRAME)) {
            last_sensor_len = short_length((uint8_t)EHSS_CAN_SENSOR_LEN);
        }
        have_last_pair = 1;
        last_alive = a;
    }
    for (kind = 0; kind < PF_KINDS; kind++) {
        if (kinds & (1u << kind)) {
            plant_faults_applied(kind, k);
        }
    }
    send_frame(EHSS_CAN_SENSOR_ID, last_pair[0], last_sensor_len);
#if !EHSS_CAN_FD
    send_frame(EHSS_CAN_POSITION_ID, last_pair[1], 8u);
#endif
    return controller_answers(last_pair[0], last_sensor_len, last_pair[1]);
}

static void reject(int rc)
{
    int why = RJ_SEQUENCE;
    if (rc == EHSS_E2E_BAD_LENGTH) {
        why = RJ_LENGTH;
    } else if (rc == EHSS_E2E_BAD_CRC) {
        why = RJ_CRC;
    } else if (rc == EHSS_E2E_BAD_COUNTER) {
        why = RJ_COUNTER;
    } else if (rc == EHSS_E2E_BAD_RANGE) {
        why = RJ_RANGE;
    }
    plant_count.rejected[why]++;
}

void plant_reject_stale(void)
{
    plant_count.rejected[RJ_SEQUENCE]++;
}

int plant_take_command(const frame_t *f, uint8_t *answers, double *u)
{
    ehss_can_command_t c;
    uint8_t alive = 0u, lost = 0u;
    int rc = ehss_can_command_unpack(&c, &alive, f->data, f->len);
    if (rc == EHSS_E2E_OK) {
        rc = ehss_e2e_sequence(&cmd_rx, alive, &lost);
    }
    if (rc != EHSS_E2E_OK) {
        plant_count.cmd_rejected++;
        plant_count.reject_codes[rc > 0 && rc < 8 ? rc : 0]++;
        reject(rc);
        return 0;
    }
    plant_count.cmd_lost += lost;
    plant_count.cmd_accepted++;
    *answers = c.sensor_alive;
    *u = (double)c.ucmd / 32767.0;
    return 1;
}

int plant_take_setpoint(const frame_t *f, uint8_t *alive)
{
    ehss_can_setpoint_t sp;
    int rc = ehss_can_setpoint_unpack(&sp, alive, f->data, f->len);
    if (rc != EHSS_E2E_OK) {
        reject(rc);
        return 0;
    }
    return 1;
}

void plant_take_other(const frame_t *f)
{
    if (f->id != EHSS_CAN_SENSOR_ID
#if !EHSS_CAN_FD
        && f->id != EHSS_CAN_POSITION_ID
#endif
        && f->id != EHSS_CAN_STATUS_ID && f->id != EHSS_CAN_COMMAND_ID
        && f->id != EHSS_CAN_SETPOINT_ID) {
        plant_count.rejected[RJ_UNKNOWN_ID]++;
    }
}

static void engage_failsafe(uint32_t k)
{
    failsafe = 1;
    plant_count.command_timeouts++;
    if (plant_count.failsafe_since < 0) {
        plant_count.failsafe_since = (int64_t)k;
    }
}

double plant_valve(int has_u, double u, uint32_t k)
{
    if (has_u) {
        u_held = u;
        missing = 0u;
        failsafe = 0;
        return u;
    }
    missing++;
    plant_count.periods_without_command++;
    if ((double)missing >= ehss_pf[EHSS_PF_COMMAND_TIMEOUT_PERIODS] && !failsafe) {
        engage_failsafe(k);
    }
    if (failsafe) {
        plant_count.failsafe_periods++;
        return ehss_pf[EHSS_PF_FAILSAFE_OPENING];
    }
    return u_held;
}

void plant_failsafe_now(uint32_t k)
{
    if (!failsafe) {
        engage_failsafe(k);
    }
}

void plant_begin_period(uint32_t lo, uint32_t k)
{
    uint32_t period;
    unsigned i;
    int kind;
    for (i = 0u; (kind = plant_faults_nth(i, &period)) >= 0; i++) {
        if (period < lo || period > k) {
            continue;
        }
        if (kind == PF_COUNTER_JUMP) {
            plant_alive = (uint8_t)((plant_alive + PF_COUNTER_JUMP_BY) % (EHSS_CAN_ALIVE_MAX + 1u));
            plant_faults_applied(PF_COUNTER_JUMP, k);
        } else if (kind == PF_SUPPLY_LOSS) {
            /* the supply pressure falls to the tank pressure from now on */
            ehss_pf[EHSS_PF_PARAMS + K_P_S] = ehss_pf[EHSS_PF_PARAMS + K_P_R];
            plant_faults_applied(PF_SUPPLY_LOSS, k);
        }
    }
}

void plant_advance(double u, uint32_t periods)
{
    uint32_t i;
    for (i = 0u; i < periods; i++) {
        ehss_plant_advance(ehss_pf + EHSS_PF_PARAMS, ehss_pf_table, plant_state, u,
                           ehss_pf[EHSS_PF_STEP_H_S], (int)ehss_pf[EHSS_PF_SUBSTEPS]);
    }
}

void plant_next_alive(void)
{
    plant_alive = (uint8_t)(plant_alive >= EHSS_CAN_ALIVE_MAX ? 0u : plant_alive + 1u);
}
