/* What every Cortex-M port shares (pl_cortex_m.c): the vector table, the reset (data, bss, a painted stack,
 * the FPU, then main) and the stack's high-water mark. The port defines pl_systick, its SysTick handler. */
#ifndef PL_CORTEX_M_H
#define PL_CORTEX_M_H

#include <stdint.h>

#define PL_REG(addr) (*(volatile uint32_t *)(addr))

void pl_systick(void);

#endif /* PL_CORTEX_M_H */
