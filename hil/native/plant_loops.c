/*
 * plant_loops.c - the native plant's loops (see plant_loops.h): lockstep, real time and the
 * compute benchmark, over the protocol (plant_protocol.c) and the receiving side
 * (plant_rx.c). Inside the real-time loop nothing allocates, prints or takes a lock.
 */
#define _DEFAULT_SOURCE 1

#include "plant_loops.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "ehss_can.h"
#include "plant_hist.h"
#include "plant_params.h"
#include "plant_protocol.h"
#include "plant_rx.h"
#include "plant_time.h"

#define SLOTS (EHSS_CAN_ALIVE_MAX + 1u)

char plant_error[200];

/* Lockstep: the counters of setpoints that came early (at most SETPOINT_AHEAD periods), taken
 * first by the wait for their counter, so a setpoint that arrives early is never dropped; only
 * accepted frames of the next periods get here, so a flood of bad, foreign or stale ones cannot
 * fill it (beyond PENDING_MAX the oldest goes, counted): PlantNode._wait_for. */
#define PENDING_MAX 16u
#define SETPOINT_AHEAD 7u
static uint8_t pending[PENDING_MAX];
static unsigned pending_n;

static unsigned ahead_of(uint8_t c, uint8_t alive)
{
    return (c + EHSS_CAN_ALIVE_MAX + 1u - alive) % (EHSS_CAN_ALIVE_MAX + 1u);
}

/* Drop the kept setpoints a counter jump passed, then take the one of counter alive. */
static int take_pending(uint8_t alive)
{
    unsigned i, n = 0u;
    int found = 0;
    for (i = 0u; i < pending_n; i++) {
        if (ahead_of(pending[i], alive) <= SETPOINT_AHEAD) {
            pending[n++] = pending[i];
        } else {
            plant_count.pending_dropped++;
        }
    }
    pending_n = n;
    for (i = 0u; i < pending_n && !found; i++) {
        if (pending[i] == alive) {
            found = 1;
            for (; i + 1u < pending_n; i++) {
                pending[i] = pending[i + 1u];
            }
            pending_n--;
        }
    }
    return found;
}

static void keep_pending(uint8_t alive)
{
    unsigned i;
    if (pending_n == PENDING_MAX) {
        for (i = 0u; i + 1u < PENDING_MAX; i++) {
            pending[i] = pending[i + 1u];
        }
        pending_n--;
        plant_count.pending_dropped++;
    }
    pending[pending_n++] = alive;
}

/* Wait, at most the peer timeout, for the accepted setpoint (want_command 0) or command
 * (want_command 1, with its u and arrival time) of the present period: its counter (a
 * command's SensorAlive) is alive, plant_alive. A setpoint up to SETPOINT_AHEAD periods early
 * is kept for its wait, any other is stale, and so is a command answering another pair (both
 * counted, dropped). 0 got it, -1 peer lost (error set), -2 end of input, -3 stopped. */
static int wait_for(int want_command, uint8_t alive, double *u, int64_t *t_ns, const char *what)
{
    int64_t timeout = (int64_t)(ehss_pf[EHSS_PF_PEER_TIMEOUT_S] * 1e9);
    int64_t deadline = plant_now_ns() + timeout;
    frame_t f;
    if (!want_command && take_pending(alive)) {
        plant_count.setpoints_accepted++;
        return 0;
    }
    while (!plant_stop) {
        int64_t left = deadline - plant_now_ns();
        uint8_t a = 0u;
        double cu = 0.0;
        int rc;
        if (timeout > 0 && left <= 0) {
            snprintf(plant_error, sizeof plant_error, "plant: no %s within %g s at step %lu: "
                     "peer lost", what, ehss_pf[EHSS_PF_PEER_TIMEOUT_S],
                     (unsigned long)plant_count.steps);
            return -1;
        }
        rc = plant_recv(&f, timeout > 0 ? (int)(left < 100000000 ? left / 1000000 + 1 : 100) : 100);
        if (rc < 0) {
            snprintf(plant_error, sizeof plant_error, "plant: end of input or receive error "
                     "while waiting for %s at step %lu", what, (unsigned long)plant_count.steps);
            return -2;
        }
        if (rc == 0) {
            continue;
        }
        if (f.id == EHSS_CAN_COMMAND_ID) {
            if (plant_take_command(&f, &a, &cu)) {
                if (want_command && a == alive) {
                    *u = cu;
                    *t_ns = f.t_ns;
                    return 0;
                }
                plant_count.cmd_mismatched++;
            }
        } else if (f.id == EHSS_CAN_SETPOINT_ID) {
            if (plant_take_setpoint(&f, &a)) {
                unsigned ahead = ahead_of(a, plant_alive);
                if (!want_command && ahead == 0u) {
                    plant_count.setpoints_accepted++;
                    return 0;
                }
                if (ahead >= 1u && ahead <= SETPOINT_AHEAD) {
                    keep_pending(a);
                } else {
                    plant_reject_stale();   /* this period's again, or an older one */
                }
            }
        } else {
            plant_take_other(&f);
        }
    }
    return -3;
}

/* The peer was lost in period k: the valve ends at its fail-safe opening, and the error says
 * so (PlantNode._peer_lost). */
static void peer_lost(uint32_t k)
{
    size_t len;
    plant_failsafe_now(k);
    len = strlen(plant_error);
    snprintf(plant_error + len, sizeof plant_error - len, "; the plant's valve went to its "
             "fail-safe opening %g at period %lld", ehss_pf[EHSS_PF_FAILSAFE_OPENING],
             (long long)plant_count.failsafe_since);
}

/* Lockstep, the peer lost in period k: its silence of the peer timeout is that many periods
 * without a command (at most the rest of the run), simulated now (PlantNode._silence). */
static void silence(uint32_t k, uint32_t n)
{
    uint32_t s = (uint32_t)(ehss_pf[EHSS_PF_PEER_TIMEOUT_S] / ehss_pf[EHSS_PF_PERIOD_S]);
    uint32_t j;
    if (s > n - k) {
        s = n - k;
    }
    for (j = 0u; j < s; j++) {
        plant_advance(plant_valve(0, 0.0, k + j), 1u);
        plant_count.silence_periods++;
    }
}

int plant_run_lockstep(void)
{
    uint32_t n = (uint32_t)ehss_pf[EHSS_PF_PERIODS];
    int64_t period_ns = (int64_t)llround(ehss_pf[EHSS_PF_PERIOD_S] * 1e9);
    uint32_t k;
    for (k = 0u; k < n; k++) {
        int64_t ts, t_cmd = 0;
        double u = 0.0;
        int has_u = 0;
        int rc;
        plant_begin_period(k, k);
        rc = wait_for(0, plant_alive, NULL, NULL, "EHSS_Setpoint");
        if (rc == 0) {
            ts = plant_now_ns();
            if (plant_send_pair(k, k)) {
                rc = wait_for(1, plant_alive, &u, &t_cmd, "EHSS_Command");
                if (rc == 0) {
                    hist_add(&hists[H_LATENCY], t_cmd - ts);
                    if (t_cmd - ts > period_ns) {
                        plant_count.deadline_misses++;  /* would have missed it in real time */
                    }
                    has_u = 1;
                }
            }
        }
        if (rc == -1) {
            silence(k, n);
            peer_lost(k);
            return 3;
        }
        if (rc != 0) {
            return rc == -2 ? 4 : 5;
        }
        u = plant_valve(has_u, u, k);
        plant_next_alive();
        plant_count.steps++;
        if (k + 1u < n) {
            plant_advance(u, 1u);
        }
    }
    return 0;
}

/* One sensor pair in flight, by its alive counter. */
typedef struct {
    int64_t t_sent;
    int64_t deadline;     /* when it was found unanswered (a miss), else 0 */
    uint8_t sent;
    uint8_t answered;
} slot_t;

static slot_t slots[SLOTS];
static double u_latest;
static int got_cmd;           /* a valid command came since the last served period */
static int64_t last_cmd_ns;

/* The slot of the pair a command answers (NULL: a counter no pair has). */
static slot_t *slot_of(uint8_t answers)
{
#if EHSS_CAN_ALIVE_MAX < 255
    return answers < SLOTS ? &slots[answers] : NULL;
#else
    return &slots[answers];     /* CAN FD: every 8-bit counter is one */
#endif
}

/* One queued command (plant_ring_drain): the latest valid one becomes u; the pair it answers
 * gets its latency, and how late it came if it missed its deadline. */
static void take_queued(const frame_t *f)
{
    uint8_t answers = 0u;
    double u = 0.0;
    if (plant_take_command(f, &answers, &u)) {
        slot_t *s = slot_of(answers);
        u_latest = u;
        got_cmd = 1;
        last_cmd_ns = f->t_ns;
        if (s != NULL && s->sent && !s->answered) {
            s->answered = 1u;
            hist_add(&hists[H_LATENCY], f->t_ns - s->t_sent);
            if (s->deadline != 0) {
                hist_add(&hists[H_MISS], f->t_ns - s->deadline);
            }
        } else {
            plant_count.cmd_unmatched++;
        }
    }
}

/* Take every frame the receive thread has queued. */
static void drain(void)
{
    plant_ring_drain(take_queued);
}

int plant_run_realtime(void)
{
    const uint32_t n = (uint32_t)ehss_pf[EHSS_PF_PERIODS];
    const int64_t T = (int64_t)llround(ehss_pf[EHSS_PF_PERIOD_S] * 1e9);
    const int64_t peer_ns = (int64_t)(ehss_pf[EHSS_PF_PEER_TIMEOUT_S] * 1e9);
    int64_t next = plant_now_ns() + (int64_t)(ehss_pf[EHSS_PF_START_DELAY_S] * 1e9);
    uint32_t k = 0u;
    uint32_t last_served = 0u;
    uint32_t first = 0u;      /* the first period not served yet (skipped ones before k) */
    int prev = -1;            /* alive counter of the last pair sent, -1 none */
    int status = 0;
    last_cmd_ns = next;
    while (k < n && !plant_stop) {
        int64_t wake, t_send, now;
        int expect;
        plant_sleep_until(next);
        if (plant_stop) {
            break;
        }
        wake = plant_now_ns();
        hist_add(&hists[H_WAKE], wake - next);
        drain();
        if (plant_rx_ended()) {
            snprintf(plant_error, sizeof plant_error, "plant: end of input or receive error "
                     "at period %lu", (unsigned long)k);
            status = 4;
            break;
        }
        if (peer_ns > 0 && wake - last_cmd_ns > peer_ns) {
            snprintf(plant_error, sizeof plant_error, "plant: no EHSS_Command for %g s at "
                     "period %lu: peer lost", ehss_pf[EHSS_PF_PEER_TIMEOUT_S], (unsigned long)k);
            peer_lost(k);
            status = 3;
            break;
        }
        if (prev >= 0 && !slots[prev].answered && slots[prev].deadline == 0) {
            plant_count.deadline_misses++;
            slots[prev].deadline = wake;
        }
        if (k > 0u) {
            plant_advance(plant_valve(got_cmd, u_latest, last_served), k - last_served);
            got_cmd = 0;
        }
        plant_begin_period(first, k);
        expect = plant_send_pair(first, k);
        t_send = plant_now_ns();
        hist_add(&hists[H_SEND], t_send - next);
        hist_add(&hists[H_COMPUTE], t_send - wake);
        first = k + 1u;
        prev = -1;
        if (expect) {
            slots[plant_alive].t_sent = t_send;
            slots[plant_alive].deadline = 0;
            slots[plant_alive].sent = 1u;
            slots[plant_alive].answered = 0u;
            prev = plant_alive;
        }
        plant_next_alive();
        plant_count.steps++;
        last_served = k;
        k++;
        /* ros2_control_node: a late period is counted and skipped, not caught up */
        next += T;
        now = plant_now_ns();
        if (next < now && k < n) {
            int64_t late = (now - next + T - 1) / T;
            uint32_t skip = late > (int64_t)(n - k) ? n - k : (uint32_t)late;
            plant_count.overruns += skip;
            plant_count.deadline_misses += skip;
            k += skip;
            next += (int64_t)skip * T;
        }
    }
    if (status == 0 && !plant_stop && plant_bus.kind != EHSS_LINUX_CAN_NONE) {
        plant_sleep_until(plant_now_ns() + (int64_t)(ehss_pf[EHSS_PF_END_GRACE_S] * 1e9));
        drain();
    }
    if (prev >= 0 && !slots[prev].answered && slots[prev].deadline == 0) {
        plant_count.deadline_misses++;
    }
    if (status == 0 && plant_stop) {
        status = 5;
    }
    return status;
}

/* The period's work without waiting or a bus: its duration into the compute histogram. */
void plant_run_compute_bench(void)
{
    const uint32_t n = (uint32_t)ehss_pf[EHSS_PF_PERIODS];
    uint32_t k;
    for (k = 0u; k < n && !plant_stop; k++) {
        int64_t t0 = plant_now_ns();
        plant_advance(0.02 * sin(0.01 * (double)k), 1u);
        (void)plant_send_pair(k, k);
        hist_add(&hists[H_COMPUTE], plant_now_ns() - t0);
        plant_next_alive();
        plant_count.steps++;
    }
}
