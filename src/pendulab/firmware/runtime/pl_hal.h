/* The hardware a pendulab board runtime needs: seven functions, written once per board (one file, a
 * port: ports/posix/hal.c, ports/qemu-mps2-an386/hal.c). The runtime calls them; the port's main loop
 * calls the runtime (pl_board.h):
 *
 *   for (;;) {
 *       while ((c = pl_hal_read_byte()) >= 0) pl_board_receive(&board, (uint8_t)c);
 *       if (sample tick due) { pl_hal_counts(counts); pl_board_sample(&board, counts, pl_hal_micros()); }
 *       if (100 ms passed and not pl_board_started(&board)) pl_board_hello(&board);
 *   }
 *
 * In hardware in the loop the host's SENSE message is the tick (pl_board_receive runs the sample with
 * the counts it carries): the port's own tick and encoders are not used. */
#ifndef PL_HAL_H
#define PL_HAL_H

#include <stddef.h>
#include <stdint.h>

#include "controller.h"

/* Send n bytes to the host (blocking until they are queued). */
void pl_hal_write(const uint8_t *data, size_t n);
/* The next byte received from the host, or -1 when none is waiting (never blocks). */
int pl_hal_read_byte(void);
/* The encoder counts now, zeroed at the model's zero position, in the order of controller.h's y. */
void pl_hal_counts(long counts[PL_NY]);
/* Drive the H-bridges: per input, a duty in [-1, 1] of the supply (sign: the direction of positive volts). */
void pl_hal_duty(const float duty[PL_NU]);
/* Microseconds on the board's clock (wrapping at 2^32). */
uint32_t pl_hal_micros(void);

/* For the REPORT after a run (0 where the board cannot tell): a free-running counter of PL_HAL_CLOCK_HZ
 * ticks (the CPU's cycles, where it has a cycle counter), and the bytes of stack used so far (its
 * high-water mark, from a stack painted at reset). */
uint32_t pl_hal_cycles(void);
uint32_t pl_hal_stack_used(void);

#endif /* PL_HAL_H */
