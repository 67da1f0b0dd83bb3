/*
 * plant_time.h - time and signals of the native plant: the monotonic clock in ns, an absolute
 * sleep, and the stop flag that SIGINT/SIGTERM raise.
 */
#ifndef EHSS_PLANT_TIME_H
#define EHSS_PLANT_TIME_H

#include <signal.h>
#include <stdint.h>

/* Set by SIGINT or SIGTERM (plant_catch_signals); every wait returns early once it is. */
extern volatile sig_atomic_t plant_stop;

/* CLOCK_MONOTONIC in ns. */
int64_t plant_now_ns(void);

/* Sleep until the absolute monotonic time t (ns); returns early only when stopped. */
void plant_sleep_until(int64_t t);

/* SIGINT/SIGTERM raise plant_stop (no SA_RESTART: waits return EINTR); SIGPIPE ignored. */
void plant_catch_signals(void);

#endif /* EHSS_PLANT_TIME_H */
