/* QEMU's mps2-an386 (Cortex-M4): code in the 4 MB SSRAM at 0, data and stack in the 4 MB at 0x20000000. */
MEMORY
{
    CODE (rx)  : ORIGIN = 0x00000000, LENGTH = 4M
    RAM  (rwx) : ORIGIN = 0x20000000, LENGTH = 4M
}
STACK_SIZE = 16K;
ENTRY(pl_reset)
SECTIONS
{
    .vectors : { KEEP(*(.vectors)) } > CODE
    .text : { *(.text*) *(.rodata*) . = ALIGN(4); } > CODE
    .ARM.exidx : { *(.ARM.exidx*) } > CODE
    __data_load = LOADADDR(.data);
    .data : { __data_start = .; *(.data*) . = ALIGN(4); __data_end = .; } > RAM AT > CODE
    .bss (NOLOAD) : { __bss_start = .; *(.bss*) *(COMMON) . = ALIGN(4); __bss_end = .; } > RAM
    .stack (NOLOAD) : { . = ALIGN(8); __stack_bottom = .; . += STACK_SIZE; __stack_top = .; } > RAM
    end = __stack_top;  /* newlib's heap, never used */
}
