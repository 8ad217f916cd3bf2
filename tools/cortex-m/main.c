/* Test firmware: the generated f32 controller (ctl.h, ctl.c from `madrc codegen --precision f32
 * --prefix ctl`) stepped over the reference run's measurement sequence (input.c, written by
 * madrc's example codegen_reference), each u kept and written to the host file u_f32.bin
 * (little-endian f32) through semihosting.
 *
 * Instruction count: QEMU runs with -icount shift=0 (the virtual clock advances 1 ns per
 * instruction) and SysTick counts that clock. A loop of a known number of instructions
 * calibrates instructions per tick; the same loop over the samples without the step is
 * subtracted, so the figure printed is the step's alone. */
#include "ctl.h"
#include "semihost.h"

extern const unsigned madrc_input_len;
extern const float madrc_input[][2];

#define MAX_SAMPLES 100000
static float u_out[MAX_SAMPLES];
static volatile float sink;

#define SYST_CSR (*(volatile unsigned long *)0xE000E010UL)
#define SYST_RVR (*(volatile unsigned long *)0xE000E014UL)
#define SYST_CVR (*(volatile unsigned long *)0xE000E018UL)

static unsigned long ticks(void)
{
    return SYST_CVR; /* counts down from 2^24 - 1 */
}

static unsigned long elapsed(unsigned long t0, unsigned long t1)
{
    return (t0 - t1) & 0xFFFFFFUL;
}

static void put_uint(unsigned long v)
{
    char buf[12];
    int i = 11;
    buf[i] = 0;
    do {
        buf[--i] = (char)('0' + v % 10);
        v /= 10;
    } while (v && i > 0);
    semihost_puts(buf + i);
}

/* 2 * 500000 instructions (subs, bne) and a few around them. */
static void known_loop(void)
{
    unsigned long n = 500000;
    __asm__ volatile("1: subs %0, %0, #1\n\tbne 1b" : "+r"(n) : : "cc");
}

int main(void)
{
    ctl_state_t s;
    unsigned k, n = madrc_input_len;
    unsigned long t0, t_cal, t_empty, t_step, per_step_x100;
    long fd;
    if (n > MAX_SAMPLES) {
        semihost_puts("input longer than MAX_SAMPLES\n");
        return 1;
    }
    SYST_RVR = 0xFFFFFFUL;
    SYST_CVR = 0;
    SYST_CSR = 5; /* enabled, processor clock, no interrupt */

    t0 = ticks();
    known_loop();
    t_cal = elapsed(t0, ticks());

    t0 = ticks();
    for (k = 0; k < n; k++) sink = madrc_input[k][0] + madrc_input[k][1];
    t_empty = elapsed(t0, ticks());

    ctl_init(&s);
    t0 = ticks();
    for (k = 0; k < n; k++) u_out[k] = ctl_step(&s, madrc_input[k][0], madrc_input[k][1]);
    t_step = elapsed(t0, ticks());

    fd = semihost_open_wb("u_f32.bin");
    if (fd < 0 || semihost_write(fd, u_out, sizeof u_out[0] * n) != 0) {
        semihost_puts("cannot write u_f32.bin on the host\n");
        return 1;
    }
    semihost_close(fd);
    /* instructions per step = (t_step - t_empty) * (1e6 / t_cal) / n, in hundredths */
    per_step_x100 = (unsigned long)((double)(t_step - t_empty) * 1.0e8 / (double)t_cal / (double)n);
    semihost_puts("samples ");
    put_uint(n);
    semihost_puts(", instructions per step ");
    put_uint(per_step_x100 / 100);
    semihost_puts(".");
    put_uint(per_step_x100 % 100 / 10);
    put_uint(per_step_x100 % 10);
    semihost_puts(" (calibration: 1e6 instructions in ");
    put_uint(t_cal);
    semihost_puts(" ticks)\n");
    return 0;
}
