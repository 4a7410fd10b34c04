/* The qemu-mps2-an386 port: pendulab's board on an emulated Cortex-M4 (QEMU's mps2-an386), its UART0 (the
 * CMSDK APB UART) on the host's pseudo-terminal. Like the posix port it has no encoders or bridge: it runs
 * in hardware-in-the-loop lock step (`pendulab rig hil`). The SysTick counts milliseconds for the HELLOs
 * and, read around each sample, the sample handler's cycles; the stack is painted at reset so that the
 * REPORT after STOP gives its high-water mark. */
#include <stdint.h>

#include "pl_board.h"
#include "pl_cortex_m.h"
#include "pl_hal.h"

#define UART_DATA PL_REG(0x40004000u)
#define UART_STATE PL_REG(0x40004004u)  /* bit 0: TX full, bit 1: RX full */
#define UART_CTRL PL_REG(0x40004008u)   /* bit 0: TX enable, bit 1: RX enable */
#define UART_BAUDDIV PL_REG(0x40004010u)
#define SYST_CSR PL_REG(0xE000E010u)
#define SYST_RVR PL_REG(0xE000E014u)
#define SYST_CVR PL_REG(0xE000E018u)
#define CLOCK_HZ 25000000u           /* the MPS2's system clock */

static volatile uint32_t milliseconds;

void pl_systick(void)
{
    milliseconds++;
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

/* The milliseconds since reset and the SysTick's ticks into the current one, read together. */
static uint32_t now(uint32_t *ms)
{
    uint32_t cvr;
    do {
        *ms = milliseconds;
        cvr = SYST_CVR;
    } while (*ms != milliseconds);
    return CLOCK_HZ / 1000u - 1u - cvr;  /* the counter counts down from CLOCK_HZ / 1000 - 1 */
}

uint32_t pl_hal_cycles(void)
{
    uint32_t ms, ticks = now(&ms);
    return ms * (CLOCK_HZ / 1000u) + ticks;
}

uint32_t pl_hal_micros(void)
{
    uint32_t ms, ticks = now(&ms);
    return ms * 1000u + ticks / (CLOCK_HZ / 1000000u);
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
