/*
 * plant_faults.h - the faults the native plant injects on purpose (option --inject
 * KIND@PERIOD[,...]): the kinds and their meaning are those of ehss.hil.native.plant_faults, applied
 * in the same places as the Python plant applies them, so a lockstep run with faults is bit
 * for bit the Python plant's too.
 */
#ifndef EHSS_PLANT_FAULTS_H
#define EHSS_PLANT_FAULTS_H

#include <stdint.h>
#include <stdio.h>

/* The kinds, in the order of ehss.hil.native.plant_faults.PLANT_FAULT_KINDS. */
enum {
    PF_BAD_CRC, PF_REPEATED_COUNTER, PF_COUNTER_JUMP, PF_SHORT_FRAME, PF_OUT_OF_RANGE,
    PF_STALE_FRAME, PF_SENSOR_STALL, PF_SUPPLY_LOSS, PF_KINDS
};

#define PF_MAX 64u           /* injections one run takes */
#define PF_COUNTER_JUMP_BY 5u

/* Parse the --inject value into the run's list: 0, or -1 with one line on stderr naming what
 * was wrong and what is allowed. */
int plant_faults_parse(const char *arg);

/* After the parameter file is read: -1 (one line on stderr) if out-of-range is injected but
 * P_S's declared range fills its field, so no raw value lies outside it; else 0. */
int plant_faults_check(void);

/* Bit (1 << kind) set for each one-period kind injected at a period lo..k: the periods since
 * the last one served (real time skips a late period; its faults go to the next one served),
 * in lockstep just k. */
unsigned plant_faults_at(uint32_t lo, uint32_t k);

/* First period of kind, or -1 if it is not injected. */
int64_t plant_faults_since(int kind);

/* The i-th injection of the run's list (in --inject order): its kind, its period into
 * *period; -1 past the end. */
int plant_faults_nth(unsigned i, uint32_t *period);

/* Record that kind took effect at period k (the result's injections_applied). */
void plant_faults_applied(int kind, uint32_t k);

/* The injections that took effect, as the JSON list of the result file. */
void plant_faults_write_applied(FILE *fh);

#endif /* EHSS_PLANT_FAULTS_H */
