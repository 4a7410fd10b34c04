/* pl_cortex_m.h: the start-up of a Cortex-M4F port, from reset to main. */
#include "pl_cortex_m.h"

#include "pl_hal.h"

#define PAINT 0xA5A5A5A5u

extern uint32_t __data_load, __data_start, __data_end, __bss_start, __bss_end, __stack_bottom, __stack_top;
int main(void);
void pl_reset(void);

static void hang(void)
{
    for (;;) {
    }
}

__attribute__((section(".vectors"), used)) static void (*const vectors[16])(void) = {
    (void (*)(void))(uintptr_t)&__stack_top, pl_reset, hang, hang, hang, hang, hang, 0, 0, 0, 0, hang, hang, 0,
    hang, pl_systick};

void pl_reset(void)
{
    uint32_t *from = &__data_load, *to = &__data_start;
    volatile uint32_t *paint;
    while (to < &__data_end)
        *to++ = *from++;
    for (to = &__bss_start; to < &__bss_end; to++)
        *to = 0;
    for (paint = &__stack_bottom; (uintptr_t)paint < (uintptr_t)&__stack_top - 256u; paint++)
        *paint = PAINT;  /* below the frames in use now */
    PL_REG(0xE000ED88u) |= 0xFu << 20;  /* CPACR: the FPU */
    __asm__ volatile("dsb\n\tisb");
    main();
    hang();
}

uint32_t pl_hal_stack_used(void)
{
    const volatile uint32_t *p = &__stack_bottom;
    while ((uintptr_t)p < (uintptr_t)&__stack_top && *p == PAINT)
        p++;
    return (uint32_t)((uintptr_t)&__stack_top - (uintptr_t)p);
}
