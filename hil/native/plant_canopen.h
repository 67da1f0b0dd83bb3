/*
 * plant_canopen.h - the native plant in a CANopen run (can.profile = "cia408"): the sensor
 * PDOs it sends to the device, the frames it waits for (the master's set-point PDO, SYNC, the
 * device's command PDO) and its lockstep loop. Which frames those are is the parameter file's
 * CO_* fields (plant_params.h), worked out by ehss.hil.native.plant_pdos from the boot values
 * of the generated object dictionary (docs/canopen.md, "The plant's PDOs").
 *
 * Lockstep, for each period k of PERIODS:
 *   1. wait for the master's set-point PDO (CO_SETPOINT_COB): period k begins;
 *   2. measure the plant (as the ehss profile's plant: Plant.measure + sensors.sense) and send
 *      every sensor PDO, its objects packed little endian in their mapped order;
 *   3. wait for SYNC (CO_SYNC_COB, 0 or 1 data bytes): the device steps on the PDOs received
 *      since the SYNC before;
 *   4. wait for the command PDO (CO_COMMAND_COB) that follows it: its valve command 0x2110.1
 *      (INTEGER16 Q15 at byte CO_COMMAND_AT) / 32767 is the valve's opening u;
 *   5. advance one period with u held (not after the last period).
 * Any other frame, a frame of the right identifier in the wrong place (a command PDO before
 * the SYNC, a set-point PDO while the plant waits for SYNC or the command) or of a wrong length
 * is counted in the result's rejected_by_reason and dropped. No awaited frame within the peer
 * timeout: the peer is lost (exit 3), and the valve goes to its fail-safe opening.
 *
 * The state and counters are those of the ehss profile's plant (plant_protocol.h,
 * plant_result.c writes them): the two protocols are never linked into one executable.
 */
#ifndef EHSS_PLANT_CANOPEN_H
#define EHSS_PLANT_CANOPEN_H

#include <stdint.h>

/* The codes of a CO_SENSOR_MAP_* field (ehss.hil.native.plant_pdos.SENSOR_CODES): entry j of
 * a PDO at bits 3j..3j+2, 0 after the last. */
enum {
    PLANT_CO_NONE = 0,
    PLANT_CO_P1,          /* pressure_a 0x2100.1, UNSIGNED16 pressure counts */
    PLANT_CO_P2,          /* pressure_b 0x2100.2 */
    PLANT_CO_PS,          /* pressure_supply 0x2100.3 */
    PLANT_CO_PR,          /* pressure_tank 0x2100.4 */
    PLANT_CO_POSITION,    /* position_actual 0x6601.1, INTEGER32 position counts */
    PLANT_CO_TEMP,        /* oil_temperature 0x2101, INTEGER16 0.1 degC */
    PLANT_CO_CODES
};

#define PLANT_CO_SENSOR_PDOS 3

/* After the parameter file is read: -1 (one line on stderr) unless its CO_* fields are whole
 * and in range (identifiers 0..0x7FF, the offset 0..6, maps 0..2^24-1) and describe a
 * CANopen lockstep run whose sensor PDOs fit their frames; else 0. */
int plant_canopen_check(void);

/* The identifiers the plant receives (the set-point PDO, SYNC, the command PDO) into ids[3]. */
void plant_canopen_rx_ids(uint32_t ids[3]);

/* The lockstep loop above: 0 done, 3 peer lost, 4 end of input or transport error, 5 stopped
 * by a signal; the reason in plant_error. */
int plant_canopen_run_lockstep(void);

#endif /* EHSS_PLANT_CANOPEN_H */
