/* A pendulab board (pl_board.h). */
#include "pl_board.h"

#include <string.h>

#include "pl_hal.h"

static const uint32_t counts_per_rev[PL_NY] = PLB_COUNTS_PER_REV;

static void send(uint8_t type, uint16_t seq, const uint8_t *body, uint8_t length)
{
    pl_packet p;
    uint8_t frame[PL_MAX_FRAME];
    p.type = type;
    p.seq = seq;
    p.length = length;
    memcpy(p.body, body, length);
    pl_hal_write(frame, pl_frame(&p, frame));
}

#if !PLB_ON_BOARD && PLB_WATCHDOG_SAMPLES > 0
static void latch(pl_board *b, uint8_t code)
{
    if (b->fault)
        return;
    b->fault = code;
    pl_board_safe(b);
    send(PL_MSG_FAULT, b->seq[PL_MSG_FAULT]++, &code, 1);
}
#endif

void pl_board_safe(pl_board *b)
{
    float zero[PL_NU];
    int i;
    for (i = 0; i < PL_NU; i++)
        zero[i] = b->volts[i] = 0.0f;
    pl_hal_duty(zero);
}

void pl_board_init(pl_board *b)
{
    memset(b, 0, sizeof *b);
    b->echo = PL_NONE;
    pl_controller_init(&b->controller);
    pl_board_safe(b);
}

void pl_board_hello(pl_board *b)
{
    uint8_t body[10 + 4 * PL_NY];
    int i;
    pl_put_u32(body, PLB_RATE_HZ);
    body[4] = PLB_INPUT_KIND;
    pl_put_f32(body + 5, PLB_SUPPLY_V);
    body[9] = PL_NY;
    for (i = 0; i < PL_NY; i++)
        pl_put_u32(body + 10 + 4 * i, counts_per_rev[i]);
    send(PL_MSG_HELLO, b->seq[PL_MSG_HELLO]++, body, (uint8_t)sizeof body);
}

int pl_board_started(const pl_board *b)
{
    return b->started;
}

static void start(pl_board *b)
{
    uint16_t seq[PL_MSG_TYPES];
    memcpy(seq, b->seq, sizeof seq);  /* a new run; the message counters go on */
    pl_board_init(b);
    memcpy(b->seq, seq, sizeof seq);
    b->started = 1;
}

void pl_board_receive(pl_board *b, uint8_t byte)
{
    pl_packet p;
    long counts[PL_NY];
    int i;
    if (!pl_receive(&b->rx, byte, &p))
        return;
    if (p.type == PL_MSG_HELLO) {
        start(b);
    } else if (p.type == PL_MSG_STOP) {
        uint8_t report[24];
        b->started = 0;
        pl_board_safe(b);
        pl_put_u32(report, b->k);
        pl_put_u32(report + 4, PL_HAL_CLOCK_HZ);
        pl_put_u32(report + 8, b->cycles_max);
        pl_put_u32(report + 12, b->k ? b->cycles_sum / b->k : 0u);
        pl_put_u32(report + 16, pl_hal_stack_used());
        pl_put_u32(report + 20, b->rx.rejected);
        send(PL_MSG_REPORT, b->seq[PL_MSG_REPORT]++, report, (uint8_t)sizeof report);
    } else if (p.type == PL_MSG_COMMAND && p.length == 6 && b->started) {
        b->echo = pl_get_u16(p.body);
        b->command = pl_get_f32(p.body + 2);
        b->pending = 1;
    } else if (p.type == PL_MSG_SENSE && p.length == 4 * PL_NY && b->started) {
        for (i = 0; i < PL_NY; i++)
            counts[i] = (long)(int32_t)pl_get_u32(p.body + 4 * i);
        b->lockstep = 1;
        pl_board_sample(b, counts, (uint32_t)((uint64_t)p.seq * 1000000u / PLB_RATE_HZ));
    } else {
        b->rx.rejected++;
    }
}

static float clip(float v, float limit)
{
    return v > limit ? limit : v < -limit ? -limit : v;
}

void pl_board_sample(pl_board *b, const long counts[PL_NY], uint32_t timestamp_us)
{
    uint8_t body[9 + 4 * PL_NY + 4 * PL_NU + 4 * PL_NX];
    uint16_t accepted = PL_NONE;
    uint32_t began = pl_hal_cycles(), cycles;
    float duty[PL_NU];
    size_t n = 0;
    int i;
#if PLB_ON_BOARD
    pl_real y[PL_NY], u[PL_NU], xhat[PL_NX];
    pl_measurement_from_counts(counts, y);
    pl_controller_step(&b->controller, y, u);
    pl_controller_estimate(&b->controller, xhat);
    for (i = 0; i < PL_NU; i++)
        b->volts[i] = (float)u[i];
#else
    if (b->pending) {
        b->held = b->command;
        accepted = b->echo;
        b->pending = 0;
        b->quiet = 0;
    } else {
        b->quiet++;
    }
#if PLB_WATCHDOG_SAMPLES > 0
    if (b->quiet >= PLB_WATCHDOG_SAMPLES)
        latch(b, PL_FAULT_WATCHDOG);
#endif
    b->volts[0] = PLB_INPUT_KIND == 1 ? b->held * PLB_SUPPLY_V : b->held;
#endif
    for (i = 0; i < PL_NU; i++) {
        b->volts[i] = b->fault ? 0.0f : clip(b->volts[i], PLB_SUPPLY_V);
        duty[i] = b->volts[i] / PLB_SUPPLY_V;
    }
    pl_hal_duty(duty);
    cycles = pl_hal_cycles() - began;  /* from the counts to the output */
    b->cycles_sum += cycles;
    b->cycles_max = cycles > b->cycles_max ? cycles : b->cycles_max;
    pl_put_u32(body, timestamp_us);
    body[4] = b->fault ? (uint8_t)(1u << (b->fault - 1u)) : 0u;
    pl_put_u16(body + 5, accepted);
    if (!(PLB_ON_BOARD || b->lockstep)) {  /* an I/O board on its own tick: the host loop's MEASUREMENT */
        for (i = 0, n = 7; i < PL_NY; i++, n += 4)
            pl_put_u32(body + n, (uint32_t)(int32_t)counts[i]);
        send(PL_MSG_MEASUREMENT, (uint16_t)b->k, body, (uint8_t)n);
    } else {
        body[7] = PL_NY;
        body[8] = PL_NU;
        for (i = 0, n = 9; i < PL_NY; i++, n += 4)
            pl_put_u32(body + n, (uint32_t)(int32_t)counts[i]);
        for (i = 0; i < PL_NU; i++, n += 4)
            pl_put_f32(body + n, b->volts[i]);
#if PLB_ON_BOARD
        for (i = 0; i < PL_NX; i++, n += 4)
            pl_put_f32(body + n, (float)xhat[i]);
#endif
        send(PL_MSG_TELEMETRY, (uint16_t)b->k, body, (uint8_t)n);
    }
    b->k++;
}
