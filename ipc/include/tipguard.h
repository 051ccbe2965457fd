/* tipguard wire messages: the byte layout of tipguard-ipc's #[repr(C)] types.
 * Checked against the Rust definitions by ipc/tests/layout.rs (size, alignment, every offset).
 * Little-endian host order (shared memory on one host). iceoryx2 type names:
 * "TipguardImuSample", "TipguardSafetyCommand", "TipguardSupervisorStatus".
 * Services (defaults): "tipguard/imu", "tipguard/command", "tipguard/status"; each name also
 * carries an event service whose notification follows every sample.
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

/* 256 bytes, alignment 8 */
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
    uint8_t reserved[6];                       /* 250 */
} TipguardSupervisorStatus;

#endif /* TIPGUARD_H */
