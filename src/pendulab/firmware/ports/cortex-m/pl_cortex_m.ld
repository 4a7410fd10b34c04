/* The sections of a Cortex-M port; the board's linker script gives MEMORY (CODE, RAM) and STACK_SIZE, then
 * INCLUDEs this. */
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
