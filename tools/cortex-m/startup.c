/* Start-up of the test firmware (tools/test-codegen-qemu.sh): the vector table, the FPU switched
 * on before any floating-point instruction, bss zeroed, main's status handed to the host through
 * semihosting. Faults end the run with a message. */
#include "semihost.h"

extern unsigned long __bss_start[], __bss_end[], __stack_top[];
int main(void);

static void fault(void)
{
    semihost_puts("fault: the firmware trapped\n");
    semihost_exit(1);
}

void reset_handler(void)
{
    unsigned long *p;
    /* CPACR: full access to the coprocessors 10 and 11 (the FPU). */
    *(volatile unsigned long *)0xE000ED88UL |= 0xFUL << 20;
    __asm__ volatile("dsb\n\tisb" ::: "memory");
    for (p = __bss_start; p < __bss_end; p++) *p = 0;
    semihost_exit(main());
}

/* Initial stack pointer, reset, NMI, hard, memory-management, bus and usage faults. */
__attribute__((section(".vectors"), used)) static void (*const vectors[7])(void) = {
    (void (*)(void))__stack_top, reset_handler, fault, fault, fault, fault, fault,
};
