/* The test firmware's memory on QEMU's mps2-an386 (Cortex-M4F): code and constants in the 4 MiB
 * SSRAM at 0x0 (where the core reads its vector table on reset), data, bss and the stack in the
 * 4 MiB SSRAM at 0x20000000. QEMU loads both from the ELF file: nothing is copied at start-up. */
ENTRY(reset_handler)
MEMORY
{
    CODE (rx) : ORIGIN = 0x00000000, LENGTH = 4M
    RAM (rwx) : ORIGIN = 0x20000000, LENGTH = 4M
}
SECTIONS
{
    .text : { KEEP(*(.vectors)) *(.text .text.*) *(.rodata .rodata.*) } > CODE
    .ARM.exidx : { *(.ARM.exidx*) } > CODE
    .data : { *(.data .data.*) } > RAM
    .bss (NOLOAD) : { __bss_start = .; *(.bss .bss.*) *(COMMON) __bss_end = .; } > RAM
    __stack_top = ORIGIN(RAM) + LENGTH(RAM);
}
