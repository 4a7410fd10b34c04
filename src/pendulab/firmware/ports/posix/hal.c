/* The posix port: the board on this computer, talking over a pseudo-terminal (tests, and users without
 * hardware). It has no encoders and no bridge: it runs in hardware-in-the-loop lock step, each sample
 * driven by the host's SENSE (`pendulab rig hil`). Prints the terminal's path on its first line. */
#define _XOPEN_SOURCE 700
#include <errno.h>
#include <fcntl.h>
#include <stdio.h>
#include <stdlib.h>
#include <sys/select.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include "pl_board.h"
#include "pl_hal.h"

static int master = -1;  /* the terminal: the port's one handle */

void pl_hal_write(const uint8_t *data, size_t n)
{
    while (n > 0) {
        ssize_t w = write(master, data, n);
        if (w < 0 && errno != EINTR && errno != EAGAIN)
            exit(1);
        if (w > 0) {
            data += w;
            n -= (size_t)w;
        }
    }
}

int pl_hal_read_byte(void)
{
    uint8_t c;
    return read(master, &c, 1) == 1 ? c : -1;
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
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (uint32_t)((uint64_t)t.tv_sec * 1000000u + (uint64_t)t.tv_nsec / 1000u);
}

uint32_t pl_hal_cycles(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (uint32_t)((uint64_t)t.tv_sec * 1000000000u + (uint64_t)t.tv_nsec);  /* ns: PL_HAL_CLOCK_HZ 1e9 */
}

uint32_t pl_hal_stack_used(void)
{
    return 0;  /* not measured on a computer */
}

static void open_terminal(void)
{
    struct termios raw;
    int slave;
    master = posix_openpt(O_RDWR | O_NOCTTY);
    if (master < 0 || grantpt(master) != 0 || unlockpt(master) != 0) {
        perror("pseudo-terminal");
        exit(1);
    }
    slave = open(ptsname(master), O_RDWR | O_NOCTTY);  /* held open: the host may come and go */
    if (slave < 0 || tcgetattr(slave, &raw) != 0) {
        perror("pseudo-terminal");
        exit(1);
    }
    raw.c_iflag &= ~(tcflag_t)(IGNBRK | BRKINT | PARMRK | ISTRIP | INLCR | IGNCR | ICRNL | IXON);
    raw.c_oflag &= ~(tcflag_t)OPOST;
    raw.c_lflag &= ~(tcflag_t)(ECHO | ECHONL | ICANON | ISIG | IEXTEN);
    raw.c_cflag &= ~(tcflag_t)(CSIZE | PARENB);
    raw.c_cflag |= CS8;
    tcsetattr(slave, TCSANOW, &raw);
    fcntl(master, F_SETFL, fcntl(master, F_GETFL) | O_NONBLOCK);
    printf("%s\n", ptsname(master));
    fflush(stdout);
}

int main(void)
{
    static pl_board board;
    int c;
    uint32_t announced;
    open_terminal();
    pl_board_init(&board);
    pl_board_hello(&board);
    announced = pl_hal_micros();
    for (;;) {
        fd_set ready;
        struct timeval wait = {0, 100000};
        FD_ZERO(&ready);
        FD_SET(master, &ready);
        select(master + 1, &ready, NULL, NULL, &wait);
        while ((c = pl_hal_read_byte()) >= 0)
            pl_board_receive(&board, (uint8_t)c);
        if (!pl_board_started(&board) && pl_hal_micros() - announced >= 100000u) {
            pl_board_hello(&board);
            announced = pl_hal_micros();
        }
    }
}
