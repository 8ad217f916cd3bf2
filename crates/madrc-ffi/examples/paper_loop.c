/* The paper's controller from C (C99): reads a measurement sequence, steps the controller once per
 * sample and writes the commands.
 *
 *   paper_loop IN OUT
 *
 * IN holds pairs (y [m], y_ref [m]) of little-endian doubles, one pair per sample; OUT receives one
 * double u [V] per sample. The controller runs twice, once on the heap and once in caller memory
 * (no heap), and the program fails unless both give the same commands. Exit codes: 0 success, 1 a
 * madrc call failed (the message names the field), 2 bad arguments or files. */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "madrc.h"

static int check(MadrcStatus s, const char *what) {
    if (s != MADRC_STATUS_OK) {
        fprintf(stderr, "%s: %s: %s (field `%s`)\n", what, madrc_status_name((int32_t)s),
                madrc_last_error(), madrc_last_error_field());
        return 1;
    }
    return 0;
}

/* Caller memory for the no-heap controller: aligned as the widest scalar types are. */
static union {
    long double ld;
    uint64_t u64;
    void *p;
    unsigned char bytes[4096];
} memory;

int main(int argc, char **argv) {
    if (argc != 3) {
        fprintf(stderr, "usage: paper_loop IN OUT\n");
        return 2;
    }
    /* The paper scenario's controller (section 5): gamma = 15 rad/s, K0 = 2.7, b > 0, the
     * published ESO gains, Ts = 1 ms, |u| <= 10 V, exact zero-order hold. */
    MadrcConfig cfg = madrc_config_default();
    const double gains[4] = {400.0, 6.0e4, 4.0e6, 1.0e8};
    cfg.order = 3;
    cfg.gamma = 15.0;
    cfg.k0 = 2.7;
    cfg.b_sign = 1.0;
    cfg.w0 = 0.0; /* use observer_gains */
    memcpy(cfg.observer_gains, gains, sizeof gains);
    cfg.ts = 1e-3;
    cfg.u_min = -10.0;
    cfg.u_max = 10.0;
    cfg.rate_max = INFINITY;

    /* A refused configuration names its field. */
    MadrcConfig bad = cfg;
    MadrcController *none = NULL;
    bad.gamma = -1.0;
    if (madrc_controller_new(&bad, &none) != MADRC_STATUS_INVALID_CONFIG ||
        strcmp(madrc_last_error_field(), "gamma") != 0 || none != NULL) {
        fprintf(stderr, "a negative gamma was not refused by name\n");
        return 1;
    }

    MadrcController *heap = NULL, *fixed = NULL;
    if (check(madrc_controller_new(&cfg, &heap), "madrc_controller_new")) return 1;
    if (madrc_controller_size() > sizeof memory.bytes ||
        (uintptr_t)memory.bytes % madrc_controller_align() != 0) {
        fprintf(stderr, "the static buffer is too small or too little aligned\n");
        return 1;
    }
    if (check(madrc_controller_init(&cfg, memory.bytes, sizeof memory.bytes, &fixed),
              "madrc_controller_init"))
        return 1;

    FILE *in = fopen(argv[1], "rb");
    FILE *out = fopen(argv[2], "wb");
    if (!in || !out) {
        fprintf(stderr, "cannot open %s or %s\n", argv[1], argv[2]);
        return 2;
    }
    double pair[2];
    long k = 0;
    while (fread(pair, sizeof(double), 2, in) == 2) {
        MadrcOutput a, b;
        if (check(madrc_controller_step(heap, pair[0], pair[1], &a), "step (heap)")) return 1;
        if (check(madrc_controller_step(fixed, pair[0], pair[1], &b), "step (caller memory)"))
            return 1;
        if (memcmp(&a.u, &b.u, sizeof a.u) != 0) {
            fprintf(stderr, "sample %ld: heap and caller-memory controllers differ\n", k);
            return 1;
        }
        if (fwrite(&a.u, sizeof a.u, 1, out) != 1) return 2;
        k++;
    }
    fclose(in);
    if (fclose(out) != 0) return 2;

    /* The state of one controller moved into the other: they continue alike. */
    size_t len = 0;
    double state[2 * MADRC_MAX_ORDER + 2];
    if (check(madrc_controller_state_len(heap, &len), "state_len")) return 1;
    if (check(madrc_controller_get_state(heap, state, len), "get_state")) return 1;
    if (check(madrc_controller_reset(fixed), "reset")) return 1;
    if (check(madrc_controller_set_state(fixed, state, len), "set_state")) return 1;
    if (madrc_controller_get_state(heap, state, len + 1) != MADRC_STATUS_BAD_LENGTH) return 1;
    if (madrc_controller_free(fixed) != MADRC_STATUS_BAD_HANDLE) return 1; /* caller memory */
    if (check(madrc_controller_free(heap), "free")) return 1;
    printf("%ld samples, madrc %s\n", k, madrc_version());
    return 0;
}
