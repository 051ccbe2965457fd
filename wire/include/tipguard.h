/* tipguard wire messages, version 3: the byte layout of tipguard-wire's #[repr(C)] types.
 * Checked against the Rust definitions by wire/tests/layout.rs (size, alignment, every offset).
 * Little-endian host order (shared memory on one host). iceoryx2 type names:
 * "TipguardImuSample" (unchanged since version 1), "TipguardSafetyCommandV3",
 * "TipguardSupervisorStatusV3", "TipguardResetRequestV3".
 * Every message but the IMU sample carries `version`; a receiver refuses another (a
 * controller stops). A controller drives through the gate below (TipguardGate, the same rules
 * as the no_std Rust crate tipguard-gate): it pins its publisher (one run_id, a new one only
 * with a fresh start: seq 0, kind AWAITING_INPUT; a seq that never goes back; one iceoryx2
 * origin), drives at tipguard_speed_limit(), never speed_scale as is, and only while the last
 * command's drive permit holds: min(permit_ns, deadline) from its receipt, and from its stamp
 * when the controller reads the supervisor's clock (one host's CLOCK_MONOTONIC).
 * The black channel (source_id, key_epoch, mac; issue 34): with keys deployed, mac is
 * HMAC-SHA256 under the role's 32-byte key, truncated to its first TIPGUARD_MAC_LEN bytes,
 * over the struct's bytes before mac as they lie in shared memory (TIPGUARD_COMMAND_MAC_OFFSET
 * and so on); key_epoch 0 means unsigned. source_id is TIPGUARD_SOURCE_SUPERVISOR on commands
 * and statuses, TIPGUARD_SOURCE_OPERATOR on requests. Verify a copy taken out of shared memory
 * before any other field (constant-time compare); a command that fails is never heard. The
 * reference is wire/src/auth.rs; key files are one line EPOCH:HEX (tipguard keys DIR).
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

#define TIPGUARD_WIRE_VERSION 3
#define TIPGUARD_MAC_LEN 16
#define TIPGUARD_SOURCE_SUPERVISOR 1
#define TIPGUARD_SOURCE_OPERATOR 2
#define TIPGUARD_COMMAND_MAC_OFFSET 80
#define TIPGUARD_STATUS_MAC_OFFSET 336
#define TIPGUARD_REQUEST_MAC_OFFSET 48
/* The longest deadline a gate accepts (ns). */
#define TIPGUARD_MAX_DEADLINE_NS 2000000000ull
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

/* SafetyCommand.stop_profile: how the drive carries out a stop (an unknown value: brake). */
#define TIPGUARD_STOP_BRAKE_AND_HOLD 0
#define TIPGUARD_STOP_CONTROLLED 1
#define TIPGUARD_STOP_CRAWL 2

/* ResetRequest.kind */
#define TIPGUARD_REQUEST_RESET 1
#define TIPGUARD_REQUEST_START 2

/* SupervisorStatus.interlock and .latch_store */
#define TIPGUARD_INTERLOCK_NONE 0
#define TIPGUARD_INTERLOCK_AWAITING_START 1
#define TIPGUARD_LATCH_STORE_OK 0
#define TIPGUARD_LATCH_STORE_FAILED 1

/* SupervisorStatus.reset_result: the answer to the last TipguardResetRequest handled. */
#define TIPGUARD_RESET_NONE 0
#define TIPGUARD_RESET_ACCEPTED 1
#define TIPGUARD_RESET_NOT_LATCHED 2
#define TIPGUARD_RESET_CAUSE_PERSISTS 3
#define TIPGUARD_RESET_STALE_STOP 4
#define TIPGUARD_RESET_OTHER_RUN 5
#define TIPGUARD_RESET_EXPIRED 6
#define TIPGUARD_RESET_DUPLICATE 7 /* also: an earlier request replayed (its stamp not after the last admitted) */
#define TIPGUARD_RESET_INVALID 8
#define TIPGUARD_RESET_AWAITING_INPUT 9
#define TIPGUARD_RESET_WRONG_VERSION 10
#define TIPGUARD_RESET_INTERLOCKED 11
#define TIPGUARD_RESET_NOT_INTERLOCKED 12
#define TIPGUARD_RESET_UNKNOWN_KIND 13
#define TIPGUARD_RESET_STARTED 14
#define TIPGUARD_RESET_UNAUTHENTICATED 15

/* 40 bytes, alignment 8 */
typedef struct TipguardImuSample {
    uint64_t seq;                    /*  0 */
    uint64_t stamp_ns;               /*  8 */
    float values[TIPGUARD_AXES];     /* 16 */
} TipguardImuSample;

/* 96 bytes, alignment 8 */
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
    uint32_t permit_ns;              /* 60: drive permit from stamp and receipt */
    uint32_t source_id;              /* 64: black channel, 0 until keys */
    uint32_t key_epoch;              /* 68: black channel, 0 until keys */
    uint8_t level;                   /* 72 */
    uint8_t requested;               /* 73 */
    uint8_t kind;                    /* 74 */
    uint8_t version;                 /* 75: TIPGUARD_WIRE_VERSION */
    uint8_t stop_profile;            /* 76: TIPGUARD_STOP_* */
    uint8_t reserved[3];             /* 77 */
    uint8_t mac[TIPGUARD_MAC_LEN];   /* 80: black channel, 0 until keys */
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

/* Gate refusals (tipguard-gate's Refusal): each latches the gate until the controller
 * restarts; nothing drives after one. */
#define TIPGUARD_REFUSED_NONE 0
#define TIPGUARD_REFUSED_WRONG_VERSION 1
#define TIPGUARD_REFUSED_FOREIGN_ORIGIN 2
#define TIPGUARD_REFUSED_NEW_RUN_WITHOUT_START 3
#define TIPGUARD_REFUSED_SEQUENCE_BACK 4
#define TIPGUARD_REFUSED_NO_RUN 5

/* The drive gate, the final stop authority at the actuator: the rules of the no_std Rust
 * crate tipguard-gate (gate/src/lib.rs), which wire/tests/gate_mirrors.rs checks this against
 * answer for answer. Allocation-free; a motor microcontroller can run it. The iceoryx2 origin
 * (128 bits) is passed as two halves. Set up with tipguard_gate_init, then per command
 * tipguard_gate_admit, and drive at tipguard_gate_speed(now) on every wake-up. */
typedef struct TipguardGate {
    uint64_t deadline_ns;     /* 0 < deadline_ns <= TIPGUARD_MAX_DEADLINE_NS */
    float slow_down_ceiling;  /* in [0, 1] */
    int shared_clock;         /* nonzero: the gate reads the supervisor's CLOCK_MONOTONIC */
    int pinned;               /* a run and origin are followed */
    uint64_t run_id, origin_hi, origin_lo, last_seq;
    int refused;              /* TIPGUARD_REFUSED_*, latched */
    int has_permit;
    uint64_t from_ns, until_ns;
    float speed;
} TipguardGate;

/* 0, or -1 for a deadline of 0 or above the cap, or a ceiling that is NaN or outside [0, 1]
 * (the gate is then unusable: drive nothing). */
static inline int tipguard_gate_init(TipguardGate *g, uint64_t deadline_ns,
                                     float slow_down_ceiling, int shared_clock) {
    TipguardGate zero = {0};
    *g = zero;
    if (deadline_ns == 0 || deadline_ns > TIPGUARD_MAX_DEADLINE_NS) return -1;
    if (!(slow_down_ceiling >= 0.0f && slow_down_ceiling <= 1.0f)) return -1;
    g->deadline_ns = deadline_ns;
    g->slow_down_ceiling = slow_down_ceiling;
    g->shared_clock = shared_clock;
    return 0;
}

/* The speed the gate lets the drive move at now_ns, in [0, 1]. */
static inline float tipguard_gate_speed(const TipguardGate *g, uint64_t now_ns) {
    if (g->refused || !g->has_permit) return 0.0f;
    if (now_ns < g->from_ns || now_ns >= g->until_ns) return 0.0f;
    return g->speed;
}

static inline uint64_t tipguard_sat_add_(uint64_t a, uint64_t b) {
    return a > UINT64_MAX - b ? UINT64_MAX : a + b;
}

/* Checks one command received at now_ns: TIPGUARD_REFUSED_NONE when admitted (its permit
 * replaces the last one), else the refusal, which latches. */
static inline int tipguard_gate_admit(TipguardGate *g, const TipguardSafetyCommand *c,
                                      uint64_t origin_hi, uint64_t origin_lo, uint64_t now_ns) {
    int refusal = TIPGUARD_REFUSED_NONE;
    uint64_t length, until;
    if (g->refused) return g->refused;
    if (c->version != TIPGUARD_WIRE_VERSION) refusal = TIPGUARD_REFUSED_WRONG_VERSION;
    else if (c->run_id == 0) refusal = TIPGUARD_REFUSED_NO_RUN;
    else if (g->pinned && c->run_id == g->run_id) {
        if (origin_hi != g->origin_hi || origin_lo != g->origin_lo)
            refusal = TIPGUARD_REFUSED_FOREIGN_ORIGIN;
        else if (c->seq <= g->last_seq) refusal = TIPGUARD_REFUSED_SEQUENCE_BACK;
    } else if (g->pinned && !(c->seq == 0 && c->kind == TIPGUARD_COMMAND_AWAITING_INPUT))
        refusal = TIPGUARD_REFUSED_NEW_RUN_WITHOUT_START;
    if (refusal != TIPGUARD_REFUSED_NONE) {
        g->refused = refusal;
        g->has_permit = 0;
        return refusal;
    }
    g->pinned = 1;
    g->run_id = c->run_id;
    g->origin_hi = origin_hi;
    g->origin_lo = origin_lo;
    g->last_seq = c->seq;
    length = c->permit_ns < g->deadline_ns ? c->permit_ns : g->deadline_ns;
    until = tipguard_sat_add_(now_ns, length);
    if (g->shared_clock) {
        uint64_t by_stamp = tipguard_sat_add_(c->stamp_ns, length);
        if (by_stamp < until) until = by_stamp;
    }
    g->has_permit = 1;
    g->from_ns = now_ns;
    g->until_ns = until;
    g->speed = tipguard_speed_limit(c, g->slow_down_ceiling);
    return TIPGUARD_REFUSED_NONE;
}

/* 352 bytes, alignment 8 */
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
    uint8_t interlock;                         /* 252: TIPGUARD_INTERLOCK_* */
    uint8_t latch_store;                       /* 253: TIPGUARD_LATCH_STORE_* */
    uint8_t reserved[2];                       /* 254 */
    uint64_t run_id;                           /* 256: this supervisor run, nonzero */
    uint64_t stop_id;                          /* 264: stop number, on across runs */
    uint64_t reset_request_id;                 /* 272: last reset request handled, 0 none */
    uint32_t reset_cause;                      /* 280: causes persisting (CAUSE_PERSISTS) */
    uint32_t resets_accepted;                  /* 284 */
    uint64_t policy_hash;                      /* 288: hash of the effective policy */
    uint64_t received_ns;                      /* 296: CLOCK_MONOTONIC when sample_seq arrived */
    uint64_t samples_dropped;                  /* 304: never judged: stale or missing */
    uint64_t model_hash;                       /* 312: the model's seal, first 64 bits */
    uint64_t profile_hash;                     /* 320: 0 for now */
    uint32_t source_id;                        /* 328: black channel, 0 until keys */
    uint32_t key_epoch;                        /* 332: black channel, 0 until keys */
    uint8_t mac[TIPGUARD_MAC_LEN];             /* 336: black channel, 0 until keys */
} TipguardSupervisorStatus;

/* An operator's request to release a latched emergency stop (kind TIPGUARD_REQUEST_RESET) or
 * to lift the restart interlock (TIPGUARD_REQUEST_START; a reset is refused while the
 * interlock holds, a start without one): it must name the supervisor run
 * (SupervisorStatus.run_id) and the stop it acknowledges (SupervisorStatus.stop_id), and is
 * refused when older than the supervisor's maximum age (default 2 s) by the host's
 * CLOCK_MONOTONIC. The answer is in the status (reset_request_id, reset_result, reset_cause). */
/* 64 bytes, alignment 8 */
typedef struct TipguardResetRequest {
    uint64_t request_id;             /*  0: nonzero, unique per request */
    uint64_t run_id;                 /*  8 */
    uint64_t stop_id;                /* 16 */
    uint64_t stamp_ns;               /* 24: CLOCK_MONOTONIC at send */
    uint32_t source_id;              /* 32: black channel, 0 until keys */
    uint32_t key_epoch;              /* 36: black channel, 0 until keys */
    uint8_t version;                 /* 40: TIPGUARD_WIRE_VERSION */
    uint8_t kind;                    /* 41: TIPGUARD_REQUEST_* */
    uint8_t reserved[6];             /* 42 */
    uint8_t mac[TIPGUARD_MAC_LEN];   /* 48: black channel, 0 until keys */
} TipguardResetRequest;

#endif /* TIPGUARD_H */
