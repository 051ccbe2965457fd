/* Runs a gate script (wire/tests/gate_mirrors.rs) through the C gate of tipguard.h.
 * stdin, one event per line:
 *   config DEADLINE_NS CEILING_BITS SHARED      a new gate (prints "config ok" or "config bad")
 *   admit RUN SEQ STAMP PERMIT SCALE_BITS LEVEL KIND VERSION ORIGIN_HI ORIGIN_LO NOW
 *                                               prints "admit CODE SPEED"
 *   speed NOW                                   prints "speed SPEED"
 * Floats travel as their f32 bit patterns (hex), speeds are printed as bit patterns too. */
#include <inttypes.h>
#include <stdio.h>
#include <string.h>

#include "tipguard.h"

static float from_bits(uint32_t bits) {
    float f;
    memcpy(&f, &bits, sizeof f);
    return f;
}

static uint32_t to_bits(float f) {
    uint32_t bits;
    f += 0.0f; /* -0 prints as 0 */
    memcpy(&bits, &f, sizeof bits);
    return bits;
}

int main(void) {
    TipguardGate gate;
    char word[16];
    memset(&gate, 0, sizeof gate);
    while (scanf("%15s", word) == 1) {
        if (strcmp(word, "config") == 0) {
            uint64_t deadline;
            uint32_t ceiling;
            int shared;
            if (scanf("%" SCNu64 " %" SCNx32 " %d", &deadline, &ceiling, &shared) != 3) return 2;
            printf("config %s\n",
                   tipguard_gate_init(&gate, deadline, from_bits(ceiling), shared) == 0 ? "ok" : "bad");
        } else if (strcmp(word, "admit") == 0) {
            TipguardSafetyCommand c;
            uint32_t scale;
            unsigned level, kind, version;
            uint64_t hi, lo, now;
            memset(&c, 0, sizeof c);
            if (scanf("%" SCNu64 " %" SCNu64 " %" SCNu64 " %" SCNu32 " %" SCNx32 " %u %u %u %" SCNu64
                      " %" SCNu64 " %" SCNu64,
                      &c.run_id, &c.seq, &c.stamp_ns, &c.permit_ns, &scale, &level, &kind, &version,
                      &hi, &lo, &now) != 11)
                return 2;
            c.speed_scale = from_bits(scale);
            c.level = (uint8_t)level;
            c.kind = (uint8_t)kind;
            c.version = (uint8_t)version;
            int code = tipguard_gate_admit(&gate, &c, hi, lo, now);
            printf("admit %d %08" PRIx32 "\n", code, to_bits(tipguard_gate_speed(&gate, now)));
        } else if (strcmp(word, "speed") == 0) {
            uint64_t now;
            if (scanf("%" SCNu64, &now) != 1) return 2;
            printf("speed %08" PRIx32 "\n", to_bits(tipguard_gate_speed(&gate, now)));
        } else {
            return 2;
        }
    }
    return 0;
}
