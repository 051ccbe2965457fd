/* tipguard wire messages, version 2: the byte layout of tipguard-wire's #[repr(C)] types.
 * Checked against the Rust definitions by wire/tests/layout.rs (size, alignment, every offset).
 * Little-endian host order (shared memory on one host). iceoryx2 type names:
 * "TipguardImuSample" (unchanged since version 1), "TipguardSafetyCommandV2",
 * "TipguardSupervisorStatusV2", "TipguardResetRequestV2".
 * Every message but the IMU sample carries `version`; a receiver refuses another (a
 * controller stops). A controller obeys tipguard_speed_limit() below, never speed_scale as is,
 * and pins its publisher: one run_id (a new one only with a fresh start: seq 0, kind
 * AWAITING_INPUT), a seq that never goes back, one iceoryx2 origin.
 * A controller refuses to start (it never drives) on a command service whose settings differ
 * from tipguard's, each of which must be exact (iceoryx2 opens a service created with more
 * room than an opener asks for, 8 publisher slots say): max_publishers 1, max_subscribers 8,
 * subscriber max buffer size 256, history size 1, safe overflow on (COMMAND_SETTINGS in
 * ipc/src/services.rs, checked as check_settings in ipc/src/ports.rs does); iceoryx2 itself
 * refuses another payload type name or size.
 * It stops by itself when no command came within its deadline, and waits for a command at
 * most until that deadline falls due, never a full wake period past it. Its wake period must
 * not exceed its deadline, and the deadline must not exceed 2000 ms (MAX_DEADLINE_MS in
 * cli/src/controller.rs and wire/python/controller.py).
 * Services (defaults): "tipguard/imu", "tipguard/command", "tipguard/status",
 * "tipguard/reset"; each name also carries an event service whose notification follows
 * every sample.
 * Axis order everywhere: ax, ay, az (m/s^2, specific force), gx, gy, gz (rad/s).
 */
#ifndef TIPGUARD_H
#define TIPGUARD_H

#include <stdint.h>

#define TIPGUARD_WIRE_VERSION 2
#define TIPGUARD_AXES 6
/* Default speed ceiling of a SlowDown: a controller never drives faster on one. */
#define TIPGUARD_SLOW_DOWN_CEILING 0.5f
#define TIPGUARD_STAGES 5 /* receive, guard, forecast, policy, publish */

/* Levels (SafetyCommand.level, SupervisorStatus.level). */
#define TIPGUARD_LEVEL_NOMINAL 0
#define TIPGUARD_LEVEL_WARNING 1
#define TIPGUARD_LEVEL_SLOW_DOWN 2
#define TIPGUARD_LEVEL_EMERGENCY_STOP 3

/* SafetyCommand.kind */
#define TIPGUARD_COMMAND_SAMPLE 0
#define TIPGUARD_COMMAND_HEARTBEAT 1
#define TIPGUARD_COMMAND_DEADLINE 2
#define TIPGUARD_COMMAND_AWAITING_INPUT 3
#define TIPGUARD_COMMAND_SHUTDOWN 4
#define TIPGUARD_COMMAND_RESET 5

/* SupervisorStatus.reset_result: the answer to the last TipguardResetRequest handled. */
#define TIPGUARD_RESET_NONE 0
#define TIPGUARD_RESET_ACCEPTED 1
#define TIPGUARD_RESET_NOT_LATCHED 2
#define TIPGUARD_RESET_CAUSE_PERSISTS 3
#define TIPGUARD_RESET_STALE_STOP 4
#define TIPGUARD_RESET_OTHER_RUN 5
#define TIPGUARD_RESET_EXPIRED 6
#define TIPGUARD_RESET_DUPLICATE 7
#define TIPGUARD_RESET_INVALID 8
#define TIPGUARD_RESET_AWAITING_INPUT 9
#define TIPGUARD_RESET_WRONG_VERSION 10

/* 40 bytes, alignment 8 */
typedef struct TipguardImuSample {
    uint64_t seq;                    /*  0 */
    uint64_t stamp_ns;               /*  8 */
    float values[TIPGUARD_AXES];     /* 16 */
} TipguardImuSample;

/* 64 bytes, alignment 8 */
typedef struct TipguardSafetyCommand {
    uint64_t seq;                    /*  0: +1 per command, 0 first */
    uint64_t stamp_ns;               /*  8: supervisor CLOCK_MONOTONIC at publish */
    uint64_t run_id;                 /* 16: the supervisor run, nonzero */
    uint64_t sample_seq;             /* 24 */
    uint64_t cause_seq;              /* 32 */
    uint64_t received_ns;            /* 40: CLOCK_MONOTONIC when sample_seq was received */
    uint32_t cause;                  /* 48 */
    uint32_t active;                 /* 52 */
    float speed_scale;               /* 56 */
    uint8_t level;                   /* 60 */
    uint8_t requested;               /* 61 */
    uint8_t kind;                    /* 62 */
    uint8_t version;                 /* 63: TIPGUARD_WIRE_VERSION */
} TipguardSafetyCommand;

/* The fastest a controller may drive on a command, in [0, 1]: speed_scale capped by its
 * level's ceiling (nominal and warning 1, slow-down `slow_down_ceiling`, stop 0); 0 for
 * another version, an unknown level or kind, a deadline, awaiting-input or shutdown kind with
 * any other level, a NaN scale or ceiling. The same rule as SafetyCommand::speed_limit. */
static inline float tipguard_speed_limit(const TipguardSafetyCommand *c, float slow_down_ceiling) {
    float ceiling;
    if (c->version != TIPGUARD_WIRE_VERSION || c->kind > TIPGUARD_COMMAND_RESET) return 0.0f;
    if (c->kind == TIPGUARD_COMMAND_DEADLINE || c->kind == TIPGUARD_COMMAND_AWAITING_INPUT ||
        c->kind == TIPGUARD_COMMAND_SHUTDOWN) return 0.0f;
    switch (c->level) {
    case TIPGUARD_LEVEL_NOMINAL: case TIPGUARD_LEVEL_WARNING: ceiling = 1.0f; break;
    case TIPGUARD_LEVEL_SLOW_DOWN:
        if (!(slow_down_ceiling >= 0.0f)) return 0.0f; /* NaN or negative */
        ceiling = slow_down_ceiling > 1.0f ? 1.0f : slow_down_ceiling; break;
    default: return 0.0f;
    }
    if (!(c->speed_scale >= 0.0f)) return 0.0f; /* NaN or negative */
    return c->speed_scale < ceiling ? c->speed_scale : ceiling;
}

/* 312 bytes, alignment 8 */
typedef struct TipguardSupervisorStatus {
    uint64_t seq;                              /*   0 */
    uint64_t stamp_ns;                         /*   8 */
    uint64_t sample_seq;                       /*  16 */
    uint64_t ticks;                            /*  24 */
    uint64_t samples_rejected;                 /*  32 */
    uint64_t overruns_total;                   /*  40 */
    uint64_t heap_allocs;                      /*  48 */
    uint64_t pool_allocs;                      /*  56 */
    uint64_t residual_seq;                     /*  64, UINT64_MAX: none yet */
    float mse[TIPGUARD_AXES];                  /*  72 */
    float mae[TIPGUARD_AXES];                  /*  96 */
    float mse_threshold[TIPGUARD_AXES];        /* 120 */
    float mae_threshold[TIPGUARD_AXES];        /* 144 */
    float roll_rad;                            /* 168 */
    float pitch_rad;                           /* 172 */
    float tilt_margin_rad;                     /* 176 */
    uint32_t tick_ns;                          /* 180 */
    uint32_t tick_max_ns;                      /* 184 */
    uint32_t budget_ns;                        /* 188 */
    uint32_t stage_ns[TIPGUARD_STAGES];        /* 192 */
    uint32_t stage_max_ns[TIPGUARD_STAGES];    /* 212 */
    uint32_t consecutive_overruns;             /* 232 */
    uint32_t active;                           /* 236 */
    uint32_t faults;                           /* 240 */
    uint32_t samples_until_judged;             /* 244 */
    uint8_t level;                             /* 248 */
    uint8_t wake_mode;                         /* 249: 0 WaitSet, 1 Listener, 2 busy poll */
    uint8_t reset_result;                      /* 250: TIPGUARD_RESET_* */
    uint8_t version;                           /* 251: TIPGUARD_WIRE_VERSION */
    uint8_t reserved[4];                       /* 252 */
    uint64_t run_id;                           /* 256: this supervisor run, nonzero */
    uint64_t stop_id;                          /* 264: stop number, on across runs */
    uint64_t reset_request_id;                 /* 272: last reset request handled, 0 none */
    uint32_t reset_cause;                      /* 280: causes persisting (CAUSE_PERSISTS) */
    uint32_t resets_accepted;                  /* 284 */
    uint64_t policy_hash;                      /* 288: hash of the effective policy */
    uint64_t received_ns;                      /* 296: CLOCK_MONOTONIC when sample_seq arrived */
    uint64_t samples_dropped;                  /* 304: never judged: stale or missing */
} TipguardSupervisorStatus;

/* An operator's request to release a latched emergency stop: it must name the supervisor run
 * (SupervisorStatus.run_id) and the stop it acknowledges (SupervisorStatus.stop_id), and is
 * refused when older than the supervisor's maximum age (default 2 s) by the host's
 * CLOCK_MONOTONIC. The answer is in the status (reset_request_id, reset_result, reset_cause). */
/* 40 bytes, alignment 8 */
typedef struct TipguardResetRequest {
    uint64_t request_id;             /*  0: nonzero, unique per request */
    uint64_t run_id;                 /*  8 */
    uint64_t stop_id;                /* 16 */
    uint64_t stamp_ns;               /* 24: CLOCK_MONOTONIC at send */
    uint8_t version;                 /* 32: TIPGUARD_WIRE_VERSION */
    uint8_t reserved[7];             /* 33 */
} TipguardResetRequest;

#endif /* TIPGUARD_H */
