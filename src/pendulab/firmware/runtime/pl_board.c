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
    if (b->run.fault)
        return;
    b->run.fault = code;
    pl_board_safe(b);
    send(PL_MSG_FAULT, b->seq[PL_MSG_FAULT]++, &code, 1);
}
#endif

void pl_board_safe(pl_board *b)
{
    float zero[PL_NU];
    int i;
    for (i = 0; i < PL_NU; i++)
        zero[i] = b->run.volts[i] = 0.0f;
    pl_hal_duty(zero);
}

static void begin(pl_board *b)  /* a run's state from the start; the controller's parameters stay */
{
    memset(&b->rx, 0, sizeof b->rx);
    memset(&b->run, 0, sizeof b->run);
    b->run.echo = PL_NONE;
    pl_controller_restart(&b->controller);
    pl_board_safe(b);
}

void pl_board_init(pl_board *b)
{
    memset(b, 0, sizeof *b);
    pl_controller_init(&b->controller);
    begin(b);
}

void pl_board_hello(pl_board *b)
{
    uint8_t body[10 + 4 * PL_NY + 7];
    uint8_t *tail = body + 10 + 4 * PL_NY;
    int i;
    pl_put_u32(body, PLB_RATE_HZ);
    body[4] = PLB_INPUT_KIND;
    pl_put_f32(body + 5, PLB_SUPPLY_V);
    body[9] = PL_NY;
    for (i = 0; i < PL_NY; i++)
        pl_put_u32(body + 10 + 4 * i, counts_per_rev[i]);
    tail[0] = (uint8_t)sizeof(pl_real);  /* the controller: its reals' width, its code, its parameters */
    pl_put_u32(tail + 1, PLB_ON_BOARD ? (uint32_t)PL_CODE_ID : 0u);
    pl_put_u16(tail + 5, (uint16_t)(PLB_ON_BOARD ? PL_NPARAM : 0));
    send(PL_MSG_HELLO, b->seq[PL_MSG_HELLO]++, body, (uint8_t)sizeof body);
}

static void put_real(uint8_t *at, pl_real v)
{
    if (sizeof(pl_real) == 4)
        pl_put_f32(at, (float)v);
    else
        pl_put_f64(at, (double)v);
}

static pl_real get_real(const uint8_t *at)
{
    return sizeof(pl_real) == 4 ? (pl_real)pl_get_f32(at) : (pl_real)pl_get_f64(at);
}

/* PARAMETERS: offset (u16), width of a value (u8), values. Taken whole or not at all: between runs, by a
 * board that runs the controller, in its width and within PL_NPARAM; answered by TAKEN (offset, count
 * taken, CRC-16 of every parameter it now holds in that width). */
static void parameters(pl_board *b, const pl_packet *p)
{
    uint8_t bytes[8], reply[6];
    unsigned first = pl_get_u16(p->body), n = 0, i;
    int k;
    uint16_t crc = 0xFFFFu;
    const unsigned width = (unsigned)sizeof(pl_real);
    if (PLB_ON_BOARD && !b->run.started && p->length >= 3 && p->body[2] == width && (p->length - 3u) % width == 0) {
        pl_real values[PL_MAX_BODY / 4];
        n = (p->length - 3u) / width;
        for (i = 0; i < n; i++)
            values[i] = get_real(p->body + 3 + width * i);
        if (pl_controller_set_parameters(&b->controller, first, n, values) != 0)
            n = 0;
    }
    for (k = 0; k < PL_NPARAM; k++) {  /* an int: no warning when a controller has none */
        put_real(bytes, b->controller.parameters[k]);
        crc = pl_crc16_update(crc, bytes, width);
    }
    pl_put_u16(reply, (uint16_t)first);
    pl_put_u16(reply + 2, (uint16_t)n);
    pl_put_u16(reply + 4, crc);
    send(PL_MSG_TAKEN, b->seq[PL_MSG_TAKEN]++, reply, (uint8_t)sizeof reply);
}

int pl_board_started(const pl_board *b)
{
    return b->run.started;
}

static void start(pl_board *b)
{
    begin(b);  /* a new run; the message counters and the parameters go on */
    b->run.started = 1;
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
    } else if (p.type == PL_MSG_PARAMETERS) {
        parameters(b, &p);
    } else if (p.type == PL_MSG_STOP) {
        uint8_t report[24];
        b->run.started = 0;
        pl_board_safe(b);
        pl_put_u32(report, b->run.k);
        pl_put_u32(report + 4, PL_HAL_CLOCK_HZ);
        pl_put_u32(report + 8, b->run.cycles_max);
        pl_put_u32(report + 12, b->run.k ? b->run.cycles_sum / b->run.k : 0u);
        pl_put_u32(report + 16, pl_hal_stack_used());
        pl_put_u32(report + 20, b->rx.rejected);
        send(PL_MSG_REPORT, b->seq[PL_MSG_REPORT]++, report, (uint8_t)sizeof report);
    } else if (p.type == PL_MSG_COMMAND && p.length == 6 && b->run.started) {
        b->run.echo = pl_get_u16(p.body);
        b->run.command = pl_get_f32(p.body + 2);
        b->run.pending = 1;
    } else if (p.type == PL_MSG_SENSE && p.length == 4 * PL_NY && b->run.started) {
        for (i = 0; i < PL_NY; i++)
            counts[i] = (long)(int32_t)pl_get_u32(p.body + 4 * i);
        b->run.lockstep = 1;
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
        b->run.volts[i] = (float)u[i];
#else
    if (b->run.pending) {
        b->run.held = b->run.command;
        accepted = b->run.echo;
        b->run.pending = 0;
        b->run.quiet = 0;
    } else {
        b->run.quiet++;
    }
#if PLB_WATCHDOG_SAMPLES > 0
    if (b->run.quiet >= PLB_WATCHDOG_SAMPLES)
        latch(b, PL_FAULT_WATCHDOG);
#endif
    b->run.volts[0] = PLB_INPUT_KIND == 1 ? b->run.held * PLB_SUPPLY_V : b->run.held;
#endif
    for (i = 0; i < PL_NU; i++) {
        b->run.volts[i] = b->run.fault ? 0.0f : clip(b->run.volts[i], PLB_SUPPLY_V);
        duty[i] = b->run.volts[i] / PLB_SUPPLY_V;
    }
    pl_hal_duty(duty);
    cycles = pl_hal_cycles() - began;  /* from the counts to the output */
    b->run.cycles_sum += cycles;
    b->run.cycles_max = cycles > b->run.cycles_max ? cycles : b->run.cycles_max;
    pl_put_u32(body, timestamp_us);
    body[4] = b->run.fault ? (uint8_t)(1u << (b->run.fault - 1u)) : 0u;
    pl_put_u16(body + 5, accepted);
    if (!(PLB_ON_BOARD || b->run.lockstep)) {  /* an I/O board on its own tick: the host loop's MEASUREMENT */
        for (i = 0, n = 7; i < PL_NY; i++, n += 4)
            pl_put_u32(body + n, (uint32_t)(int32_t)counts[i]);
        send(PL_MSG_MEASUREMENT, (uint16_t)b->run.k, body, (uint8_t)n);
    } else {
        body[7] = PL_NY;
        body[8] = PL_NU;
        for (i = 0, n = 9; i < PL_NY; i++, n += 4)
            pl_put_u32(body + n, (uint32_t)(int32_t)counts[i]);
        for (i = 0; i < PL_NU; i++, n += 4)
            pl_put_f32(body + n, b->run.volts[i]);
#if PLB_ON_BOARD
        for (i = 0; i < PL_NX; i++, n += 4)
            pl_put_f32(body + n, (float)xhat[i]);
#endif
        send(PL_MSG_TELEMETRY, (uint16_t)b->run.k, body, (uint8_t)n);
    }
    b->run.k++;
}
