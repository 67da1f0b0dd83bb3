/*
 * plant_canopen.c - the native plant in a CANopen run (see plant_canopen.h): the sensor PDOs
 * measured and sent, the set-point PDO, SYNC and the command PDO awaited, the lockstep loop
 * around the inner loop (plant_core.c). Also the plant's state and counters for the result
 * file (plant_result.c), which the ehss profile's executable has from plant_protocol.c,
 * plant_loops.c and plant_rx.c.
 */
#define _DEFAULT_SOURCE 1

#include "plant_canopen.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "plant_hist.h"
#include "plant_loops.h"
#include "plant_params.h"
#include "plant_protocol.h"
#include "plant_rx.h"
#include "plant_time.h"

plant_counts_t plant_count = {.failsafe_since = -1};
double plant_state[EHSS_PLANT_NSTATE];
char plant_error[200];
ehss_linux_can_t plant_bus;
uint32_t ring_dropped;            /* no receive thread in lockstep: stays 0 */

#define CODE_BITS 3u
#define MAP_ENTRIES 8u
#define FRAME_BUF 64u             /* room for every frame ehss_linux_can_read() may fill */

/* The identifier or map of a CO_* field (plant_canopen_check: whole and in range). */
static uint32_t field(int f)
{
    return (uint32_t)ehss_pf[f];
}

static unsigned code_at(uint32_t map, unsigned j)
{
    return (unsigned)((map >> (CODE_BITS * j)) & 7u);
}

static unsigned code_bytes(unsigned code)
{
    return code == PLANT_CO_POSITION ? 4u : 2u;
}

static int bad(const char *what)
{
    fprintf(stderr, EHSS_PLANT_PROG ": parameter file: %s\n", what);
    return -1;
}

/* A whole number 0..hi (then field() converts it exactly). */
static int whole(double v, double hi)
{
    return v >= 0.0 && v <= hi && floor(v) == v;
}

int plant_canopen_check(void)
{
    uint32_t sync, setpoint, command;
    int i;
    for (i = EHSS_PF_CO_SYNC_COB; i <= EHSS_PF_CO_SENSOR_MAP_3; i++) {
        int is_map = i > EHSS_PF_CO_COMMAND_AT && (i - EHSS_PF_CO_SENSOR_COB_1) % 2 == 1;
        if (i == EHSS_PF_CO_COMMAND_AT ? !whole(ehss_pf[i], 6.0)
            : is_map ? !whole(ehss_pf[i], 16777215.0) : !whole(ehss_pf[i], 2047.0)) {
            fprintf(stderr, EHSS_PLANT_PROG ": parameter file line %d: got %g; allowed: %s\n",
                    2 + i, ehss_pf[i], i == EHSS_PF_CO_COMMAND_AT ? "a whole byte offset 0..6"
                    : is_map ? "a whole number 0..2^24-1" : "a whole 11-bit COB-ID 0..0x7FF");
            return -1;
        }
    }
    sync = field(EHSS_PF_CO_SYNC_COB);
    setpoint = field(EHSS_PF_CO_SETPOINT_COB);
    command = field(EHSS_PF_CO_COMMAND_COB);
    if (sync == 0u || setpoint == 0u || command == 0u) {
        return bad("CO_SYNC_COB, CO_SETPOINT_COB, CO_COMMAND_COB: got 0; allowed: the "
                   "parameter file of a CANopen run (can.profile = \"cia408\")");
    }
    if (sync == setpoint || sync == command || setpoint == command) {
        return bad("CO_SYNC_COB, CO_SETPOINT_COB, CO_COMMAND_COB: allowed: three identifiers");
    }
    if (ehss_pf[EHSS_PF_MODE] != 0.0) {
        return bad("MODE: got 1 (real time); allowed: 0 (lockstep: a CANopen run steps on its "
                   "master's SYNC)");
    }
    for (i = 0; i < PLANT_CO_SENSOR_PDOS; i++) {
        uint32_t cob = field(EHSS_PF_CO_SENSOR_COB_1 + 2 * i);
        uint32_t map = field(EHSS_PF_CO_SENSOR_MAP_1 + 2 * i);
        unsigned j, bytes = 0u, ended = 0u;
        for (j = 0u; j < MAP_ENTRIES; j++) {
            unsigned c = code_at(map, j);
            if (c == PLANT_CO_NONE) {
                ended = 1u;
            } else if (ended || c >= PLANT_CO_CODES) {
                return bad("CO_SENSOR_MAP_*: allowed: codes 1..6, none after a 0");
            } else {
                bytes += code_bytes(c);
            }
        }
        if (bytes > 8u || (cob == 0u) != (bytes == 0u)) {
            return bad("CO_SENSOR_COB_*, CO_SENSOR_MAP_*: allowed: no PDO (both 0), or an "
                       "identifier with objects of at most 8 bytes");
        }
        if (cob != 0u && (cob == sync || cob == setpoint || cob == command)) {
            return bad("CO_SENSOR_COB_*: allowed: an identifier the plant does not receive");
        }
    }
    return 0;
}

void plant_canopen_rx_ids(uint32_t ids[3])
{
    ids[0] = field(EHSS_PF_CO_SETPOINT_COB);
    ids[1] = field(EHSS_PF_CO_SYNC_COB);
    ids[2] = field(EHSS_PF_CO_COMMAND_COB);
}

/* counts = clamp(round(value / lsb), 0, max), rounding half to even (nearbyint in the default
 * rounding mode, as Python's round): ehss.hil.sim.sensors.quantise, as plant_protocol.c. */
static double quantise(double value, double lsb, double max_counts)
{
    double r = nearbyint(value / lsb);
    if (!(r >= 0.0)) {
        return 0.0;       /* also NaN */
    }
    return r > max_counts ? max_counts : r;
}

/* beta ln(m / V), floored at 0: ehss.hil.sim.plant.Plant.pressures, as plant_protocol.c. */
static double chamber(double m, double vol, double beta)
{
    return m > vol ? beta * log(m / vol) : 0.0;
}

/* 0x2101, INTEGER16 in 0.1 degC: 10 temp_c rounded half to even, saturated to
 * -32768..32767 (NaN: -32768). */
static uint16_t oil_temp_raw(double temp_c)
{
    double r = nearbyint(temp_c * 10.0);
    int32_t v;
    if (!(r >= -32768.0)) {
        v = -32768;                          /* also NaN */
    } else {
        v = r > 32767.0 ? 32767 : (int32_t)r;
    }
    return (uint16_t)((uint32_t)v & 0xFFFFu); /* two's complement bits of the INTEGER16 */
}

/* The value of code c from the plant's state, as the bits of its CANopen type. */
static uint32_t measured(unsigned c)
{
    const double *pf = ehss_pf;
    const double *k = pf + EHSS_PF_PARAMS;
    const double *st = plant_state;
    const double plsb = pf[EHSS_PF_P_LSB_PA], pmax = pf[EHSS_PF_P_MAX_COUNTS];
    const double y = st[ST_Y];
    switch (c) {
    case PLANT_CO_P1:
        return (uint32_t)quantise(chamber(st[ST_M1], k[K_VH] + k[K_A1] * y, k[K_BETA]), plsb,
                                  pmax);
    case PLANT_CO_P2:
        return (uint32_t)quantise(chamber(st[ST_M2], k[K_VH] + k[K_A2] * (k[K_STROKE] - y),
                                          k[K_BETA]), plsb, pmax);
    case PLANT_CO_PS:
        return (uint32_t)quantise(k[K_P_S], plsb, pmax);
    case PLANT_CO_PR:
        return (uint32_t)quantise(k[K_P_R], plsb, pmax);
    case PLANT_CO_POSITION:   /* 0..X_MAX_COUNTS (< 2^24): the same bits as INTEGER32 */
        return (uint32_t)quantise(y, pf[EHSS_PF_X_LSB_M], pf[EHSS_PF_X_MAX_COUNTS]);
    default:
        return oil_temp_raw(st[ST_TEMP_C]);
    }
}

static void send_frame(uint32_t id, const uint8_t *buf, uint8_t len)
{
    if (ehss_linux_can_send(&plant_bus, id, len, buf) == 0) {
        plant_count.frames_sent++;
    } else {
        plant_count.tx_failed++;
    }
}

/* Every sensor PDO of the present state. */
static void send_sensors(void)
{
    int i;
    for (i = 0; i < PLANT_CO_SENSOR_PDOS; i++) {
        uint32_t cob = field(EHSS_PF_CO_SENSOR_COB_1 + 2 * i);
        uint32_t map = field(EHSS_PF_CO_SENSOR_MAP_1 + 2 * i);
        uint8_t buf[FRAME_BUF];
        unsigned j, at = 0u;
        if (cob == 0u) {
            continue;
        }
        memset(buf, 0, sizeof buf);
        for (j = 0u; j < MAP_ENTRIES && code_at(map, j) != PLANT_CO_NONE; j++) {
            unsigned c = code_at(map, j), b;
            uint32_t v = measured(c);
            for (b = 0u; b < code_bytes(c); b++) {
                buf[at++] = (uint8_t)((v >> (8u * b)) & 0xFFu);
            }
        }
        send_frame(cob, buf, (uint8_t)at);
    }
}

/* One received frame, or 0 timeout / -1 end of input or error (as plant_recv of plant_rx.c). */
static int recv_frame(frame_t *f, int timeout_ms)
{
    uint8_t data[FRAME_BUF];
    for (;;) {
        int rc = ehss_linux_can_wait(&plant_bus, timeout_ms);
        if (rc <= 0) {
            return rc;
        }
        rc = ehss_linux_can_read(&plant_bus, &f->id, &f->len, data);
        if (rc < 0) {
            return -1;
        }
        if (rc > 0) {
            memcpy(f->data, data, sizeof f->data);
            f->t_ns = plant_now_ns();
            return 1;
        }
    }
}

enum { WAIT_SETPOINT, WAIT_SYNC, WAIT_COMMAND };
static const char *const wait_names[3] = {"set-point PDO", "SYNC", "command PDO"};

/* A frame out of place or of a wrong length: counted by reason, dropped. */
static void reject(int why)
{
    plant_count.rejected[why]++;
}

/* Wait, at most the peer timeout, for the frame `what` of period k: 0 got it (a command's
 * opening into *u, its arrival into *t_ns), -1 peer lost (error set), -2 end of input, -3
 * stopped. */
static int wait_for(int what, double *u, int64_t *t_ns)
{
    const uint32_t want = what == WAIT_SETPOINT ? field(EHSS_PF_CO_SETPOINT_COB)
        : what == WAIT_SYNC ? field(EHSS_PF_CO_SYNC_COB) : field(EHSS_PF_CO_COMMAND_COB);
    const unsigned at = (unsigned)field(EHSS_PF_CO_COMMAND_AT);
    const int64_t timeout = (int64_t)(ehss_pf[EHSS_PF_PEER_TIMEOUT_S] * 1e9);
    const int64_t deadline = plant_now_ns() + timeout;
    frame_t f;
    while (!plant_stop) {
        int64_t left = deadline - plant_now_ns();
        int rc;
        if (timeout > 0 && left <= 0) {
            snprintf(plant_error, sizeof plant_error, "plant: no %s within %g s at step %lu: "
                     "peer lost", wait_names[what], ehss_pf[EHSS_PF_PEER_TIMEOUT_S],
                     (unsigned long)plant_count.steps);
            return -1;
        }
        rc = recv_frame(&f, timeout > 0 ? (int)(left < 100000000 ? left / 1000000 + 1 : 100)
                                        : 100);
        if (rc < 0) {
            snprintf(plant_error, sizeof plant_error, "plant: end of input or receive error "
                     "while waiting for the %s at step %lu", wait_names[what],
                     (unsigned long)plant_count.steps);
            return -2;
        }
        if (rc == 0) {
            continue;
        }
        if (f.id != want) {
            /* another one of the three, out of its place (or a foreign frame on stdio) */
            reject(f.id == field(EHSS_PF_CO_SETPOINT_COB) || f.id == field(EHSS_PF_CO_SYNC_COB)
                   || f.id == field(EHSS_PF_CO_COMMAND_COB) ? RJ_SEQUENCE : RJ_UNKNOWN_ID);
            if (f.id == field(EHSS_PF_CO_COMMAND_COB)) {
                plant_count.cmd_mismatched++;
            }
        } else if (what == WAIT_SYNC && f.len > 1u) {
            reject(RJ_LENGTH);
        } else if (what == WAIT_COMMAND && (f.len > 8u || f.len < at + 2u)) {
            plant_count.cmd_rejected++;
            reject(RJ_LENGTH);
        } else {
            if (what == WAIT_COMMAND) {
                uint16_t raw = (uint16_t)(f.data[at] | (f.data[at + 1u] << 8));
                /* INTEGER16 from its two's complement bits, without an implementation-defined
                 * conversion */
                int32_t q15 = raw >= 0x8000u ? (int32_t)raw - 65536 : (int32_t)raw;
                *u = (double)q15 / 32767.0;
                *t_ns = f.t_ns;
                plant_count.cmd_accepted++;
            } else if (what == WAIT_SETPOINT) {
                plant_count.setpoints_accepted++;
            }
            return 0;
        }
    }
    return -3;
}

/* The peer was lost in period k: the valve's fail-safe opening from then on, said in the
 * error. */
static void peer_lost(uint32_t k)
{
    size_t len = strlen(plant_error);
    plant_count.command_timeouts++;
    plant_count.failsafe_since = (int64_t)k;
    snprintf(plant_error + len, sizeof plant_error - len, "; the plant's valve went to its "
             "fail-safe opening %g at period %lu", ehss_pf[EHSS_PF_FAILSAFE_OPENING],
             (unsigned long)k);
}

int plant_canopen_run_lockstep(void)
{
    const uint32_t n = (uint32_t)ehss_pf[EHSS_PF_PERIODS];
    const int64_t period_ns = (int64_t)llround(ehss_pf[EHSS_PF_PERIOD_S] * 1e9);
    uint32_t k;
    for (k = 0u; k < n; k++) {
        double u = 0.0;
        int64_t t_sent = 0, t_cmd = 0;
        int rc = wait_for(WAIT_SETPOINT, NULL, NULL);
        if (rc == 0) {
            send_sensors();
            t_sent = plant_now_ns();
            rc = wait_for(WAIT_SYNC, NULL, NULL);
        }
        if (rc == 0) {
            rc = wait_for(WAIT_COMMAND, &u, &t_cmd);
        }
        if (rc == -1) {
            peer_lost(k);
            return 3;
        }
        if (rc != 0) {
            return rc == -2 ? 4 : 5;
        }
        hist_add(&hists[H_LATENCY], t_cmd - t_sent);
        if (t_cmd - t_sent > period_ns) {
            plant_count.deadline_misses++;      /* would have missed it in real time */
        }
        plant_count.steps++;
        if (k + 1u < n) {
            ehss_plant_advance(ehss_pf + EHSS_PF_PARAMS, ehss_pf_table, plant_state, u,
                               ehss_pf[EHSS_PF_STEP_H_S], (int)ehss_pf[EHSS_PF_SUBSTEPS]);
        }
    }
    return 0;
}
