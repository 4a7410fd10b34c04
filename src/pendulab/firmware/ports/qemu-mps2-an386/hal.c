/* The qemu-mps2-an386 port: pendulab's board on an emulated Cortex-M4 (QEMU's mps2-an386), its UART0 (the
 * CMSDK APB UART) on the host's pseudo-terminal. Like the posix port it has no encoders or bridge: it runs
 * in hardware-in-the-loop lock step (`pendulab rig hil`). The SysTick counts milliseconds for the HELLOs
 * and, read around each sample, the sample handler's cycles; the stack is painted at reset so that the
 * REPORT after STOP gives its high-water mark. */
#include <stdint.h>

#include "pl_board.h"
#include "pl_hal.h"

#define REG(addr) (*(volatile uint32_t *)(addr))
#define UART_DATA REG(0x40004000u)
#define UART_STATE REG(0x40004004u)  /* bit 0: TX full, bit 1: RX full */
#define UART_CTRL REG(0x40004008u)   /* bit 0: TX enable, bit 1: RX enable */
#define UART_BAUDDIV REG(0x40004010u)
#define SYST_CSR REG(0xE000E010u)
#define SYST_RVR REG(0xE000E014u)
#define SYST_CVR REG(0xE000E018u)
#define CPACR REG(0xE000ED88u)
#define CLOCK_HZ 25000000u           /* the MPS2's system clock */
#define PAINT 0xA5A5A5A5u

extern uint32_t __data_load, __data_start, __data_end, __bss_start, __bss_end, __stack_bottom, __stack_top;
int main(void);
void pl_reset(void);
void pl_systick(void);
static void hang(void)
{
    for (;;) {
    }
}

__attribute__((section(".vectors"), used)) static void (*const vectors[16])(void) = {
    (void (*)(void))(uintptr_t)&__stack_top, pl_reset, hang, hang, hang, hang, hang, 0, 0, 0, 0, hang, hang, 0,
    hang, pl_systick};

static volatile uint32_t milliseconds;

void pl_systick(void)
{
    milliseconds++;
}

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
    CPACR |= 0xFu << 20;  /* the FPU */
    __asm__ volatile("dsb\n\tisb");
    main();
    hang();
}

void pl_hal_write(const uint8_t *data, size_t n)
{
    while (n--) {
        while (UART_STATE & 1u) {
        }
        UART_DATA = *data++;
    }
}

int pl_hal_read_byte(void)
{
    return (UART_STATE & 2u) ? (int)(UART_DATA & 0xFFu) : -1;
}

void pl_hal_counts(long counts[PL_NY])
{
    int i;
    for (i = 0; i < PL_NY; i++)
        counts[i] = 0;  /* no encoders: SENSE brings the counts */
}

void pl_hal_duty(const float duty[PL_NU])
{
    (void)duty;  /* no bridge: the output goes to the host in TELEMETRY */
}

uint32_t pl_hal_micros(void)
{
    uint32_t ms, cvr;
    do {
        ms = milliseconds;
        cvr = SYST_CVR;
    } while (ms != milliseconds);
    return ms * 1000u + (CLOCK_HZ / 1000u - 1u - cvr) / (CLOCK_HZ / 1000000u);
}

uint32_t pl_hal_cycles(void)
{
    uint32_t ms, cvr;
    do {
        ms = milliseconds;
        cvr = SYST_CVR;
    } while (ms != milliseconds);
    return ms * (CLOCK_HZ / 1000u) + (CLOCK_HZ / 1000u - 1u - cvr);
}

uint32_t pl_hal_stack_used(void)
{
    const volatile uint32_t *p = &__stack_bottom;
    while ((uintptr_t)p < (uintptr_t)&__stack_top && *p == PAINT)
        p++;
    return (uint32_t)((uintptr_t)&__stack_top - (uintptr_t)p);
}

int main(void)
{
    static pl_board board;
    int c;
    uint32_t announced;
    UART_BAUDDIV = 16u;
    UART_CTRL = 3u;
    SYST_RVR = CLOCK_HZ / 1000u - 1u;
    SYST_CVR = 0;
    SYST_CSR = 7u;  /* processor clock, interrupt, enable */
    pl_board_init(&board);
    pl_board_hello(&board);
    announced = milliseconds;
    for (;;) {
        while ((c = pl_hal_read_byte()) >= 0)
            pl_board_receive(&board, (uint8_t)c);
        if (!pl_board_started(&board) && milliseconds - announced >= 100u) {
            pl_board_hello(&board);
            announced = milliseconds;
        }
    }
}
