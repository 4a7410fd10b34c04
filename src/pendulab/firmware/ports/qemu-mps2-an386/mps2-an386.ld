/* QEMU's mps2-an386 (Cortex-M4): code in the 4 MB SSRAM at 0, data and stack in the 4 MB at 0x20000000. */
MEMORY
{
    CODE (rx)  : ORIGIN = 0x00000000, LENGTH = 4M
    RAM  (rwx) : ORIGIN = 0x20000000, LENGTH = 4M
}
STACK_SIZE = 16K;
INCLUDE pl_cortex_m.ld
