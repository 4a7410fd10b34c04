/* pendulab's board <-> host protocol: framing, CRC and byte order (pl_protocol.h). */
#include "pl_protocol.h"

#include <string.h>

uint16_t pl_crc16(const uint8_t *data, size_t n)
{
    return pl_crc16_update(0xFFFFu, data, n);
}

uint16_t pl_crc16_update(uint16_t crc, const uint8_t *data, size_t n)
{
    size_t i;
    int bit;
    for (i = 0; i < n; i++) {
        crc ^= (uint16_t)(data[i] << 8);
        for (bit = 0; bit < 8; bit++)
            crc = (crc & 0x8000u) ? (uint16_t)((crc << 1) ^ 0x1021u) : (uint16_t)(crc << 1);
    }
    return crc;
}

size_t pl_cobs_encode(const uint8_t *in, size_t n, uint8_t *out)
{
    size_t code_at = 0, w = 1, i;
    uint8_t code = 1;
    for (i = 0; i < n; i++) {
        if (in[i] == 0) {
            out[code_at] = code;
            code_at = w++;
            code = 1;
        } else {
            out[w++] = in[i];
            if (++code == 0xFFu) {
                out[code_at] = code;
                code_at = w++;
                code = 1;
            }
        }
    }
    out[code_at] = code;
    return w;
}

long pl_cobs_decode(const uint8_t *in, size_t n, uint8_t *out, size_t capacity)
{
    size_t i = 0, w = 0, j;
    while (i < n) {
        uint8_t code = in[i];
        if (code == 0 || i + code > n)
            return -1;
        for (j = 1; j < code; j++) {
            if (in[i + j] == 0 || w >= capacity)
                return -1;
            out[w++] = in[i + j];
        }
        i += code;
        if (code < 0xFFu && i < n) {
            if (w >= capacity)
                return -1;
            out[w++] = 0;
        }
    }
    return (long)w;
}

size_t pl_frame(const pl_packet *p, uint8_t out[PL_MAX_FRAME])
{
    uint8_t packet[PL_MAX_PACKET];
    size_t n = 5u + p->length, length;
    packet[0] = PL_PROTOCOL_VERSION;
    packet[1] = p->type;
    pl_put_u16(packet + 2, p->seq);
    packet[4] = p->length;
    memcpy(packet + 5, p->body, p->length);
    pl_put_u16(packet + n, pl_crc16(packet, n));
    out[0] = 0;
    length = pl_cobs_encode(packet, n + 2u, out + 1);
    out[length + 1] = 0;
    return length + 2u;
}

int pl_receive(pl_receiver *r, uint8_t byte, pl_packet *p)
{
    uint8_t packet[PL_MAX_PACKET];
    long n;
    if (byte != 0) {
        if (r->n < sizeof r->frame)
            r->frame[r->n++] = byte;
        else
            r->overflow = 1;
        return 0;
    }
    if (r->n == 0)
        return 0;
    n = r->overflow ? -1 : pl_cobs_decode(r->frame, r->n, packet, sizeof packet);
    r->n = 0;
    r->overflow = 0;
    if (n < 7 || pl_get_u16(packet + n - 2) != pl_crc16(packet, (size_t)n - 2u) || packet[0] != PL_PROTOCOL_VERSION
        || packet[4] != (uint8_t)(n - 7)) {
        r->rejected++;
        return 0;
    }
    p->type = packet[1];
    p->seq = pl_get_u16(packet + 2);
    p->length = packet[4];
    memcpy(p->body, packet + 5, p->length);
    return 1;
}

void pl_put_u16(uint8_t *at, uint16_t v)
{
    at[0] = (uint8_t)(v & 0xFFu);
    at[1] = (uint8_t)(v >> 8);
}

void pl_put_u32(uint8_t *at, uint32_t v)
{
    int i;
    for (i = 0; i < 4; i++)
        at[i] = (uint8_t)(v >> (8 * i));
}

void pl_put_f32(uint8_t *at, float v)
{
    uint32_t bits;
    memcpy(&bits, &v, sizeof bits);
    pl_put_u32(at, bits);
}

void pl_put_f64(uint8_t *at, double v)
{
    uint64_t bits;
    memcpy(&bits, &v, sizeof bits);
    pl_put_u32(at, (uint32_t)bits);
    pl_put_u32(at + 4, (uint32_t)(bits >> 32));
}

uint16_t pl_get_u16(const uint8_t *at)
{
    return (uint16_t)(at[0] | (at[1] << 8));
}

uint32_t pl_get_u32(const uint8_t *at)
{
    return (uint32_t)at[0] | ((uint32_t)at[1] << 8) | ((uint32_t)at[2] << 16) | ((uint32_t)at[3] << 24);
}

float pl_get_f32(const uint8_t *at)
{
    uint32_t bits = pl_get_u32(at);
    float v;
    memcpy(&v, &bits, sizeof v);
    return v;
}

double pl_get_f64(const uint8_t *at)
{
    uint64_t bits = (uint64_t)pl_get_u32(at) | (uint64_t)pl_get_u32(at + 4) << 32;
    double v;
    memcpy(&v, &bits, sizeof v);
    return v;
}
