/* tipguard wire messages: the byte layout of tipguard-ipc's #[repr(C)] types.
 * Checked against the Rust definitions by ipc/tests/layout.rs (size, alignment, every offset).
 * Little-endian host order (shared memory on one host). iceoryx2 type names:
 * "TipguardImuSample", "TipguardSafetyCommand", "TipguardSupervisorStatus",
 * "TipguardResetRequest".
 * Services (defaults): "tipguard/imu", "tipguard/command", "tipguard/status",
 * "tipguard/reset"; each name also carries an event service whose notification follows
 * every sample.
 * Axis order everywhere: ax, ay, az (m/s^2, specific force), gx, gy, gz (rad/s).
 */
#ifndef TIPGUARD_H
#define TIPGUARD_H

#include <stdint.h>

#define TIPGUARD_AXES 6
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

/* 40 bytes, alignment 8 */
typedef struct TipguardImuSample {
    uint64_t seq;                    /*  0 */
    uint64_t stamp_ns;               /*  8 */
    float values[TIPGUARD_AXES];     /* 16 */
} TipguardImuSample;

/* 48 bytes, alignment 8 */
typedef struct TipguardSafetyCommand {
    uint64_t seq;                    /*  0 */
    uint64_t stamp_ns;               /*  8 */
    uint64_t sample_seq;             /* 16 */
    uint64_t cause_seq;              /* 24 */
    uint32_t cause;                  /* 32 */
    uint32_t active;                 /* 36 */
    float speed_scale;               /* 40 */
    uint8_t level;                   /* 44 */
    uint8_t requested;               /* 45 */
    uint8_t kind;                    /* 46 */
    uint8_t reserved;                /* 47 */
} TipguardSafetyCommand;

/* 288 bytes, alignment 8 */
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
    uint8_t reserved[5];                       /* 251 */
    uint64_t run_id;                           /* 256: this supervisor run, nonzero */
    uint64_t stop_id;                          /* 264: emergency stops latched so far */
    uint64_t reset_request_id;                 /* 272: last reset request handled, 0 none */
    uint32_t reset_cause;                      /* 280: causes persisting (CAUSE_PERSISTS) */
    uint32_t resets_accepted;                  /* 284 */
} TipguardSupervisorStatus;

/* An operator's request to release a latched emergency stop: it must name the supervisor run
 * (SupervisorStatus.run_id) and the stop it acknowledges (SupervisorStatus.stop_id), and is
 * refused when older than the supervisor's maximum age (default 2 s) by the host's
 * CLOCK_MONOTONIC. The answer is in the status (reset_request_id, reset_result, reset_cause). */
/* 32 bytes, alignment 8 */
typedef struct TipguardResetRequest {
    uint64_t request_id;             /*  0: nonzero, unique per request */
    uint64_t run_id;                 /*  8 */
    uint64_t stop_id;                /* 16 */
    uint64_t stamp_ns;               /* 24: CLOCK_MONOTONIC at send */
} TipguardResetRequest;

#endif /* TIPGUARD_H */
