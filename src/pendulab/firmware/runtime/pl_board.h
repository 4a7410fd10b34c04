/* A pendulab board: the sample handler, the protocol's board side, the watchdog and the safe stop.
 *
 * board_config.h (written by `pendulab export firmware`) says how the board runs:
 *   PLB_ON_BOARD 1   the exported controller runs here: counts -> pl_measurement_from_counts ->
 *                    pl_controller_step -> duty, and a TELEMETRY per sample (the host supervises: HELLO
 *                    starts a run, STOP ends it);
 *   PLB_ON_BOARD 0   an I/O board (one input): a MEASUREMENT per sample, the host's COMMAND applied at the next sample,
 *                    the held one when none came, zero volts and a latched FAULT after
 *                    PLB_WATCHDOG_SAMPLES samples without one.
 * A latched fault holds zero volts until the host's next HELLO (a new run) restarts the board.
 * HELLO announces the controller's code (PL_CODE_ID) and its PL_NPARAM parameters: between runs the host
 * may send new values for them (PARAMETERS), which the following runs use; a new run keeps them. */
#ifndef PL_BOARD_H
#define PL_BOARD_H

#include <stdint.h>

#include "board_config.h"
#include "controller.h"
#include "pl_protocol.h"

#ifndef PL_HAL_CLOCK_HZ
#define PL_HAL_CLOCK_HZ 0u  /* the rate of pl_hal_cycles (the port's build defines it; 0: no counter) */
#endif
#define PL_FAULT_WATCHDOG 1u
#define PL_FAULT_HOST 5u

typedef struct {
    uint8_t started;             /* the host answered HELLO: samples are sent */
    uint8_t lockstep;            /* SENSE messages drive the samples (hardware in the loop) */
    uint8_t fault;               /* the latched fault's code, 0 if none */
    uint8_t pending;             /* a COMMAND arrived for the next sample */
    uint16_t echo;               /* its echo */
    float command;               /* its value (volts or duty, as HELLO announced) */
    float held;                  /* the command in force */
    uint32_t quiet;              /* samples in a row without a command */
    uint32_t k;                  /* the samples of this run */
    float volts[PL_NU];          /* the voltages applied over the latest sample */
    uint32_t cycles_max;         /* the sample handler's cycles (pl_hal_cycles), most and in all */
    uint32_t cycles_sum;
} pl_run;  /* what a run holds: all zero (echo PL_NONE) when the host's HELLO starts one */

typedef struct {
    pl_controller controller;    /* its parameters persist across runs: the host sets them between */
    pl_receiver rx;
    uint16_t seq[PL_MSG_TYPES];  /* the next HELLO's, FAULT's, ... numbers (a sample's is its k) */
    pl_run run;
} pl_board;

void pl_board_init(pl_board *b);
/* The safe stop: zero volts on every output now. */
void pl_board_safe(pl_board *b);
/* Announce the board (HELLO); the port calls it every 100 ms until pl_board_started. */
void pl_board_hello(pl_board *b);
int pl_board_started(const pl_board *b);
/* One byte from the host: HELLO (re)starts a run, COMMAND is taken at the next sample, STOP ends the
 * run (answered by a REPORT: samples, cycles per sample, stack), SENSE runs a sample on its counts,
 * PARAMETERS (between runs, controller on board) sets controller parameters, answered by TAKEN. */
void pl_board_receive(pl_board *b, uint8_t byte);
/* The sample handler: counts (the encoders now) to the output and the message of the sample. */
void pl_board_sample(pl_board *b, const long counts[PL_NY], uint32_t timestamp_us);

#endif /* PL_BOARD_H */
