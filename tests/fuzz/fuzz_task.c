/*
 * fuzz_task.c - libFuzzer harness for the control task (firmware/core/ehss_task.c) over the
 * in-memory port (firmware/linux/ehss_port_shim.c).
 *
 * Input: byte 0 sets the start mode (bit 0: compensator_on; bit 1: lockstep); then a program of
 * operations, one opcode byte each (low 3 bits):
 *   0, 1  push a frame built by the generated pack: a message (modulo 3: sensor, position,
 *         setpoint), an alive counter, 4 bytes per member (any value: pack saturates); op 1
 *         also pushes the matching EHSS_Position right after an EHSS_Sensor, with the same
 *         counter, so complete sensor pairs are frequent;
 *   2     push a raw frame: an identifier (one of ours or anything, modulo 0x800), a length
 *         byte (0..255: the shim refuses > 64) and 8 data bytes (zero beyond);
 *   3     ehss_task_poll;   4  ehss_task_tick;   5  set the microsecond clock (uint32);
 *   6     a burst: the next byte's low 6 bits count polls-with-ticks.
 * After each operation every frame the task sent is popped and checked.
 * Asserts:
 *   - every frame sent is 8 bytes with the identifier of EHSS_Command or EHSS_Status;
 *   - every EHSS_Command (and EHSS_Status) unpacks, accepted: length, E2E CRC with its data
 *     ID, counter and every value in its declared range (so UCmd in [-32767, 32767]), and
 *     consecutive commands carry consecutive alive counters (none repeated or skipped);
 *   - a command with its Fault bit set (a latched fault) has UCmd = 0 and EHSS_FLAG_FAULT in
 *     LoopFlags; when the task reports a latched fault (ehss_task_fault != 0) after an
 *     operation, the last command sent during it has Fault = 1 (a latch is always followed by a
 *     command); the port's fault output follows the latch;
 *   - a status frame's Faulted agrees with its FaultCode, a code of the DBC's value table
 *     (0..EHSS_TASK_FAULT_SUPPLY_LOSS);
 *   - poll never reports more steps than commands sent;
 *   - the oil temperature the task keeps (oil_temp_dc) is always in -40..150 degC (0.1 degC
 *     counts -400..1500), whatever frames came;
 *   - no crash and no undefined behaviour (ASan + UBSan, no recovery).
 */
#include "fuzz_can_msgs.h"
#include "ehss_task.h"
#include "ehss_port_shim.h"

static const uint32_t OUR_IDS[] = {EHSS_CAN_SENSOR_ID, EHSS_CAN_POSITION_ID,
                                   EHSS_CAN_SETPOINT_ID, EHSS_CAN_COMMAND_ID,
                                   EHSS_CAN_STATUS_ID};

typedef struct {
    ehss_e2e_rx_t rx_cmd;
    ehss_e2e_rx_t rx_status;
    uint32_t commands;
} checker_t;

static void push_packed(fuzz_in_t *in, int pair)
{
    /* sensor, position, setpoint are FUZZ_MSGS[0], [1], [3] */
    static const uint8_t which[3] = {0u, 1u, 3u};
    static const uint32_t ids[3] = {EHSS_CAN_SENSOR_ID, EHSS_CAN_POSITION_ID,
                                    EHSS_CAN_SETPOINT_ID};
    uint8_t k = (uint8_t)(fuzz_u8(in) % 3u);
    uint8_t alive = fuzz_u8(in);
    union { ehss_can_sensor_t a; ehss_can_position_t b; ehss_can_setpoint_t d; } s;
    const fuzz_msg_t *m = &FUZZ_MSGS[which[k]];
    uint8_t buf[EHSS_CAN_FRAME_LEN];
    uint8_t i;
    memset(&s, 0, sizeof s);
    for (i = 0u; i < m->n_fields; i++) {
        fuzz_set_raw(&s, &m->f[i], fuzz_u32(in));
    }
    m->pack(buf, &s, alive);
    (void)ehss_shim_push_rx(ids[k], (uint8_t)EHSS_CAN_FRAME_LEN, buf);
    if (pair && k == 0u) {
        ehss_can_position_t p;
        p.position = fuzz_u32(in) % 200001u;
        p.p_r = (uint16_t)(fuzz_u16(in) % 50001u);
        p.oil_temp = (uint16_t)(fuzz_u16(in) % 1901u);
        ehss_can_position_pack(buf, &p, alive);
        (void)ehss_shim_push_rx(EHSS_CAN_POSITION_ID, (uint8_t)EHSS_CAN_FRAME_LEN, buf);
    }
}

static void push_raw(fuzz_in_t *in)
{
    uint8_t sel = fuzz_u8(in);
    uint32_t id = sel < 0xF0u ? OUR_IDS[sel % 5u] : (fuzz_u16(in) & 0x7FFu);
    uint8_t len = fuzz_u8(in);
    uint8_t buf[EHSS_FRAME_DATA_MAX] = {0};
    uint8_t i;
    for (i = 0u; i < 8u; i++) {
        buf[i] = fuzz_u8(in);
    }
    if ((sel & 0x10u) && len == 8u && (id == EHSS_CAN_SENSOR_ID || id == EHSS_CAN_POSITION_ID ||
                                       id == EHSS_CAN_SETPOINT_ID)) {
        buf[0] = ehss_e2e_crc((uint16_t)id, buf, 8u);   /* get past the CRC */
    }
    (void)ehss_shim_push_rx(id, len, buf);
}

/* Pop and check every frame sent; returns the number of commands. */
static uint32_t drain(const ehss_task_t *t, checker_t *c)
{
    uint32_t id;
    uint8_t len;
    uint8_t d[EHSS_FRAME_DATA_MAX];
    uint32_t n = 0u;
    uint8_t latched = ehss_task_fault(t);
    uint8_t last_fault = 0xFFu;   /* Fault bit of the last command sent, 0xFF: none */
    while (ehss_shim_pop_tx(&id, &len, d)) {
        uint8_t alive = 0u, lost = 0u;
        FUZZ_CHECK(len == EHSS_CAN_FRAME_LEN);
        if (id == EHSS_CAN_COMMAND_ID) {
            ehss_can_command_t cmd;
            int rc = ehss_can_command_unpack(&cmd, &alive, d, len);
            FUZZ_CHECK(rc == EHSS_E2E_OK);
            fuzz_check_ranges(&FUZZ_MSGS[2], &cmd);
            FUZZ_CHECK(ehss_e2e_sequence(&c->rx_cmd, alive, &lost) == EHSS_E2E_OK);
            FUZZ_CHECK(lost == 0u);
            if (cmd.fault) {
                FUZZ_CHECK(cmd.ucmd == 0);
                FUZZ_CHECK((cmd.loop_flags & EHSS_FLAG_FAULT) != 0u);
            }
            last_fault = cmd.fault;
            n++;
        } else if (id == EHSS_CAN_STATUS_ID) {
            ehss_can_status_t st;
            int rc = ehss_can_status_unpack(&st, &alive, d, len);
            FUZZ_CHECK(rc == EHSS_E2E_OK);
            fuzz_check_ranges(&FUZZ_MSGS[4], &st);
            FUZZ_CHECK(ehss_e2e_sequence(&c->rx_status, alive, &lost) == EHSS_E2E_OK);
            FUZZ_CHECK(lost == 0u);
            FUZZ_CHECK(st.faulted == (st.fault_code != 0u ? 1u : 0u));
            FUZZ_CHECK(st.fault_code <= EHSS_TASK_FAULT_SUPPLY_LOSS);
        } else {
            fprintf(stderr, "task sent a frame with id 0x%x\n", (unsigned)id);
            abort();
        }
    }
    /* a latch is always followed by a command in the same call, so a fault in force now
     * shows in the last command sent since the previous check */
    if (latched != 0u && last_fault != 0xFFu) {
        FUZZ_CHECK(last_fault == 1u);
    }
    FUZZ_CHECK(ehss_shim_fault_output() == (latched != 0u ? 1u : 0u));
    c->commands += n;
    return n;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    fuzz_in_t in = {data, size};
    static ehss_task_t t;   /* static: the task state is large for a fuzzer's stack frame */
    checker_t c;
    uint8_t mode = fuzz_u8(&in);
    uint32_t ops = 0u;
    memset(&c, 0, sizeof c);
    ehss_shim_reset();
    ehss_shim_set_micros(0u);
    ehss_task_init(&t, (uint8_t)(mode & 1u));
    t.lockstep = (uint8_t)((mode >> 1) & 1u);
    FUZZ_CHECK(ehss_task_fault(&t) == 0u && ehss_shim_fault_output() == 0u);
    while (in.n > 0u && ops < 4096u) {
        uint8_t op = (uint8_t)(fuzz_u8(&in) & 7u);
        ops++;
        switch (op) {
        case 0: case 1: push_packed(&in, op == 1u); break;
        case 2: push_raw(&in); break;
        case 3: {
            int steps = ehss_task_poll(&t);
            FUZZ_CHECK(steps >= 0);
            FUZZ_CHECK(drain(&t, &c) >= (uint32_t)steps);
            break;
        }
        case 4: ehss_task_tick(&t); break;
        case 5: ehss_shim_set_micros(fuzz_u32(&in)); break;
        default: {
            uint8_t k = (uint8_t)(fuzz_u8(&in) & 63u);
            while (k-- > 0u) {
                int steps = ehss_task_poll(&t);
                FUZZ_CHECK(drain(&t, &c) >= (uint32_t)steps);
                ehss_task_tick(&t);
                (void)drain(&t, &c);
            }
            break;
        }
        }
        (void)drain(&t, &c);
        /* the oil temperature kept is one a verified pair can carry: -40..150 degC */
        FUZZ_CHECK(t.oil_temp_dc >= -400 && t.oil_temp_dc <= 1500);
    }
    return 0;
}
