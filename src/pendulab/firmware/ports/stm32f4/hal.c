/* The stm32f4 port: pendulab's board on an STM32F405/407 (a Cortex-M4F; compiled in CI, not run there: no
 * board is attached). Registers by address, from RM0090; no vendor library. After reset the chip runs on
 * its 16 MHz HSI oscillator, which this port keeps (set CLOCK_HZ and the PLL for more).
 *
 *   encoder 1: TIM2 in encoder mode x4, PA0 / PA1 (AF1), 32 bits
 *   encoder 2: TIM3 in encoder mode x4, PA6 / PA7 (AF2), 16 bits extended to 32 in software
 *   bridge:    TIM1 PWM at 20 kHz, CH1 on PA8 and CH2 on PA9 (AF1); direction on PB0 and PB1
 *   host:      USART2 at 115200 baud, TX PA2, RX PA3 (AF7)
 *   tick:      SysTick at PLB_RATE_HZ; cycles: the DWT cycle counter (pl_cortex_m.c: start-up, stack)
 *
 * Zero the encoders (power up) with the pendulum where the model's zero is, or add the offset in
 * pl_hal_counts. */
#include <stdint.h>

#include "pl_board.h"
#include "pl_cortex_m.h"
#include "pl_hal.h"

#define REG(addr) PL_REG(addr)
#define CLOCK_HZ 16000000u
#define RCC 0x40023800u
#define GPIOA 0x40020000u
#define GPIOB 0x40020400u
#define TIM1 0x40010000u
#define TIM2 0x40000000u
#define TIM3 0x40000400u
#define USART2 0x40004400u
#define PWM_HZ 20000u

static volatile uint32_t ticks;  /* samples due, counted by the SysTick */

void pl_systick(void)
{
    ticks++;
}

static void pin(uint32_t gpio, int n, uint32_t mode, uint32_t alternate)
{
    REG(gpio + 0x00u) = (REG(gpio + 0x00u) & ~(3u << (2 * n))) | (mode << (2 * n));
    if (mode == 2u) {
        uint32_t afr = gpio + (n < 8 ? 0x20u : 0x24u);
        int shift = 4 * (n % 8);
        REG(afr) = (REG(afr) & ~(0xFu << shift)) | (alternate << shift);
    }
}

static void encoder(uint32_t tim)
{
    REG(tim + 0x08u) = 3u;                     /* SMCR: encoder mode 3, both edges of both inputs */
    REG(tim + 0x18u) = (1u << 0) | (1u << 8);  /* CCMR1: CC1S = TI1, CC2S = TI2 */
    REG(tim + 0x2Cu) = 0xFFFFFFFFu;            /* ARR: the counter's whole range */
    REG(tim + 0x24u) = 0;
    REG(tim + 0x00u) = 1u;                     /* CEN */
}

static void init(void)
{
    REG(RCC + 0x30u) |= 3u;                    /* AHB1ENR: GPIOA, GPIOB */
    REG(RCC + 0x40u) |= (1u << 0) | (1u << 1) | (1u << 17);  /* APB1ENR: TIM2, TIM3, USART2 */
    REG(RCC + 0x44u) |= 1u;                    /* APB2ENR: TIM1 */
    pin(GPIOA, 0, 2u, 1u);
    pin(GPIOA, 1, 2u, 1u);
    pin(GPIOA, 6, 2u, 2u);
    pin(GPIOA, 7, 2u, 2u);
    pin(GPIOA, 8, 2u, 1u);
    pin(GPIOA, 9, 2u, 1u);
    pin(GPIOA, 2, 2u, 7u);
    pin(GPIOA, 3, 2u, 7u);
    pin(GPIOB, 0, 1u, 0u);
    pin(GPIOB, 1, 1u, 0u);
    encoder(TIM2);
    encoder(TIM3);
    REG(TIM1 + 0x28u) = 0;                     /* PSC */
    REG(TIM1 + 0x2Cu) = CLOCK_HZ / PWM_HZ - 1u; /* ARR */
    REG(TIM1 + 0x18u) = (6u << 4) | (1u << 3) | (6u << 12) | (1u << 11);  /* CCMR1: PWM mode 1, preload */
    REG(TIM1 + 0x20u) = (1u << 0) | (1u << 4); /* CCER: CH1, CH2 */
    REG(TIM1 + 0x44u) = 1u << 15;              /* BDTR: MOE */
    REG(TIM1 + 0x00u) = (1u << 7) | 1u;        /* CR1: ARPE, CEN */
    REG(USART2 + 0x08u) = CLOCK_HZ / 115200u;  /* BRR */
    REG(USART2 + 0x0Cu) = (1u << 13) | (1u << 3) | (1u << 2);  /* CR1: UE, TE, RE */
    REG(0xE000EDFCu) |= 1u << 24;              /* DEMCR: TRCENA */
    REG(0xE0001000u) |= 1u;                    /* DWT_CTRL: CYCCNTENA */
    REG(0xE000E014u) = CLOCK_HZ / PLB_RATE_HZ - 1u;  /* SysTick: the sample tick */
    REG(0xE000E018u) = 0;
    REG(0xE000E010u) = 7u;
}

void pl_hal_write(const uint8_t *data, size_t n)
{
    while (n--) {
        while (!(REG(USART2 + 0x00u) & (1u << 7))) {
        }
        REG(USART2 + 0x04u) = *data++;
    }
}

int pl_hal_read_byte(void)
{
    return (REG(USART2 + 0x00u) & (1u << 5)) ? (int)(REG(USART2 + 0x04u) & 0xFFu) : -1;
}

void pl_hal_counts(long counts[PL_NY])
{
    static uint16_t last;   /* TIM3's 16 bits, extended */
    static int32_t wide;
    uint16_t now = (uint16_t)REG(TIM3 + 0x24u);
    int i;
    wide += (int16_t)(uint16_t)(now - last);
    last = now;
    for (i = 0; i < PL_NY; i++)
        counts[i] = i == 0 ? (long)(int32_t)REG(TIM2 + 0x24u) : i == 1 ? (long)wide : 0;
}

void pl_hal_duty(const float duty[PL_NU])
{
    uint32_t top = CLOCK_HZ / PWM_HZ;
    int i;
    for (i = 0; i < PL_NU && i < 2; i++) {
        float d = duty[i] < 0.0f ? -duty[i] : duty[i];
        REG(TIM1 + 0x34u + 4u * (uint32_t)i) = (uint32_t)(d * (float)top + 0.5f);
        REG(GPIOB + 0x18u) = duty[i] < 0.0f ? (1u << i) : (1u << (i + 16));  /* BSRR: direction */
    }
}

uint32_t pl_hal_micros(void)
{
    return REG(0xE0001004u) / (CLOCK_HZ / 1000000u);
}

uint32_t pl_hal_cycles(void)
{
    return REG(0xE0001004u);  /* DWT_CYCCNT */
}

int main(void)
{
    static pl_board board;
    long counts[PL_NY];
    uint32_t done = 0, announced = 0;
    int c;
    init();
    pl_board_init(&board);
    for (;;) {
        while ((c = pl_hal_read_byte()) >= 0)
            pl_board_receive(&board, (uint8_t)c);
        if (ticks != done) {  /* a sample is due */
            done = ticks;
            pl_hal_counts(counts);
            if (pl_board_started(&board) && !board.run.lockstep)
                pl_board_sample(&board, counts, pl_hal_micros());
            else if (done - announced >= PLB_RATE_HZ / 10u) {
                pl_board_hello(&board);
                announced = done;
            }
        }
    }
}
