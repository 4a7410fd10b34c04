/* pendulab's board <-> host protocol, version 2 (docs/protocol.md): COBS frames between zero bytes,
 * packets of version, type, sequence, length, body and CRC-16/CCITT-FALSE, integers little-endian.
 * Portable C99, no allocation; the board's side of pendulab.rig.protocol. */
#ifndef PL_PROTOCOL_H
#define PL_PROTOCOL_H

#include <stddef.h>
#include <stdint.h>

#define PL_PROTOCOL_VERSION 2u
#define PL_MSG_HELLO 1u
#define PL_MSG_MEASUREMENT 2u
#define PL_MSG_COMMAND 3u
#define PL_MSG_FAULT 4u
#define PL_MSG_STOP 5u
#define PL_MSG_SENSE 6u      /* host -> board, hardware in the loop: the counts of the next sample */
#define PL_MSG_TELEMETRY 7u  /* board -> host: a sample with the output applied and the estimate */
#define PL_MSG_REPORT 8u     /* board -> host, after STOP: the run's samples, cycles per sample and stack */
#define PL_MSG_PARAMETERS 9u /* host -> board, between runs: controller parameters from an offset */
#define PL_MSG_TAKEN 10u     /* board -> host: how many of them it took, and the CRC of all it holds */
#define PL_MSG_TYPES 11u

#define PL_NONE 0xFFFFu      /* MEASUREMENT.accepted when no command arrived for the sample */
#define PL_MAX_BODY 255u
#define PL_MAX_PACKET (5u + PL_MAX_BODY + 2u)
#define PL_MAX_FRAME (PL_MAX_PACKET + PL_MAX_PACKET / 254u + 3u)  /* COBS overhead and two delimiters */

typedef struct {
    uint8_t type;
    uint16_t seq;
    uint8_t length;
    uint8_t body[PL_MAX_BODY];
} pl_packet;

typedef struct {
    uint8_t frame[PL_MAX_FRAME];
    size_t n;          /* bytes since the last delimiter */
    uint8_t overflow;  /* more bytes than any frame: dropped at the next delimiter */
    uint32_t rejected; /* frames that did not check */
} pl_receiver;

/* CRC-16/CCITT-FALSE: polynomial 0x1021, initial 0xFFFF ("123456789" -> 0x29B1). */
uint16_t pl_crc16(const uint8_t *data, size_t n);
/* The same CRC continued over more bytes (pl_crc16(d, n) is pl_crc16_update(0xFFFF, d, n)). */
uint16_t pl_crc16_update(uint16_t crc, const uint8_t *data, size_t n);
/* COBS: out holds n + n / 254 + 1 bytes, none of them zero; returns its length. */
size_t pl_cobs_encode(const uint8_t *in, size_t n, uint8_t *out);
/* The inverse; returns the decoded length, or -1 for input no encoder writes or longer than capacity. */
long pl_cobs_decode(const uint8_t *in, size_t n, uint8_t *out, size_t capacity);
/* The frame of packet p on the wire (0x00 | COBS(packet, CRC) | 0x00); returns its length. */
size_t pl_frame(const pl_packet *p, uint8_t out[PL_MAX_FRAME]);
/* Feed one received byte; returns 1 when it completes a packet that checks (then in *p). */
int pl_receive(pl_receiver *r, uint8_t byte, pl_packet *p);

void pl_put_u16(uint8_t *at, uint16_t v);
void pl_put_u32(uint8_t *at, uint32_t v);
void pl_put_f32(uint8_t *at, float v);
void pl_put_f64(uint8_t *at, double v);
uint16_t pl_get_u16(const uint8_t *at);
uint32_t pl_get_u32(const uint8_t *at);
float pl_get_f32(const uint8_t *at);
double pl_get_f64(const uint8_t *at);

#endif /* PL_PROTOCOL_H */
