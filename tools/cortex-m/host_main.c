/* Host driver of a generated controller (prefix ctl) for tools/test-codegen-qemu.sh: reads
 * (y [m], y_ref [m]) pairs of little-endian doubles from argv[1], steps the controller in its own
 * precision REAL (-DREAL=float or double) and writes each u [V] to argv[2]. */
#include <stdio.h>

#include "ctl.h"

int main(int argc, char **argv)
{
    FILE *in, *out;
    double p[2];
    ctl_state_t s;
    if (argc != 3) return 2;
    in = fopen(argv[1], "rb");
    out = fopen(argv[2], "wb");
    if (!in || !out) return 2;
    ctl_init(&s);
    while (fread(p, sizeof p[0], 2, in) == 2) {
        REAL u = ctl_step(&s, (REAL)p[0], (REAL)p[1]);
        if (fwrite(&u, sizeof u, 1, out) != 1) return 2;
    }
    return fclose(out) == 0 ? 0 : 2;
}
