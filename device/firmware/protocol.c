#include "protocol.h"
#include "blake2s.h"
#include "cobs.h"
#include "crc16.h"
#include <string.h>

#if defined(BAND_BENCH) && defined(__AVR__)
/* Benchmark build only: PB1 is high while a tag is computed, for cycle counting in simavr. */
#include <avr/io.h>
#define MAC_BEGIN() (PORTB |= _BV(PB1), DDRB |= _BV(PB1))
#define MAC_END() (PORTB &= (uint8_t)~_BV(PB1))
#else
#define MAC_BEGIN() ((void)0)
#define MAC_END() ((void)0)
#endif

static uint32_t get32(const uint8_t *p)
{
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) |
           ((uint32_t)p[3] << 24);
}

static void put32(uint8_t *p, uint32_t v)
{
    p[0] = (uint8_t)v;
    p[1] = (uint8_t)(v >> 8);
    p[2] = (uint8_t)(v >> 16);
    p[3] = (uint8_t)(v >> 24);
}

/* key NULL: the all-zero key (PAIR frames), without 32 zero bytes in RAM. */
static void tag_with_key(const uint8_t *key, const uint8_t *msg, uint8_t len, uint8_t *tag)
{
    MAC_BEGIN();
    blake2s(tag, TAG_LEN, key, KEY_LEN, msg, len);
    MAC_END();
}

/* Tag with the band's key from the cached post-key-block state: one compression per MAC. */
static void tag_cached(const band_t *b, const uint8_t *msg, uint8_t len, uint8_t *tag)
{
    blake2s_ctx ctx;
    MAC_BEGIN();
    memcpy(ctx.h, b->kh, sizeof ctx.h);
    ctx.t[0] = 64;
    ctx.t[1] = 0;
    ctx.c = 0;
    ctx.outlen = TAG_LEN;
    blake2s_update(&ctx, msg, len);
    blake2s_final(&ctx, tag);
    MAC_END();
}

/* Constant-time so the comparison does not leak how many tag bytes matched. */
static uint8_t tag_equal(const uint8_t *a, const uint8_t *b)
{
    uint8_t d = 0, i;
    for (i = 0; i < TAG_LEN; i++)
        d |= a[i] ^ b[i];
    return d == 0;
}

void band_set_key(band_t *b, const uint8_t *key)
{
    blake2s_ctx ctx;
    if (key)
        memcpy(b->key, key, KEY_LEN);
    else
        memset(b->key, 0, KEY_LEN);
    blake2s_init(&ctx, TAG_LEN, key, KEY_LEN);
    blake2s_flush_block(&ctx);
    memcpy(b->kh, ctx.h, sizeof b->kh);
}

void band_init(band_t *b, const uint8_t *key, uint32_t high_water, uint32_t tx_seq,
               uint8_t pairing)
{
    memset(b, 0, sizeof *b);
    band_set_key(b, key);
    b->high_water = high_water;
    b->tx_seq = tx_seq;
    b->pairing = pairing;
}

void band_rx_clear(band_t *b)
{
    b->rx_len = 0;
    b->rx_skip = 0;
}

int band_rx_byte(band_t *b, uint8_t byte)
{
    if (byte == 0) {
        if (b->rx_skip || b->rx_len == 0) {
            band_rx_clear(b);
            return 0;
        }
        return 1;
    }
    if (b->rx_skip)
        return 0;
    if (b->rx_len >= RX_CHUNK_MAX) {
        b->rx_skip = 1;
        b->rx_len = 0;
        return 0;
    }
    b->rx[b->rx_len++] = byte;
    return 0;
}

static uint8_t body_len_ok(uint8_t type, uint8_t n)
{
    switch (type) {
    case T_GOAL: return n == 10;
    case T_CLEAR: return n == 4;
    case T_PING: return n == 0;
    case T_TEST: return n == 1;
    case T_PAIR: return n == KEY_LEN;
    default: return 0;
    }
}

void band_handle_chunk(band_t *b, uint8_t *chunk, uint8_t len, band_result_t *res)
{
    uint8_t tag[TAG_LEN];
    int n;
    uint8_t mlen;
    memset(res, 0, sizeof *res);
    res->dropped = 1;
    res->pkt = chunk;
    /* Step 1: framing, length and CRC failures are silent. In-place decoding is safe: COBS
     * output never overtakes its input. */
    n = cobs_decode(chunk, len, chunk, PKT_MAX);
    if (n < PKT_MIN)
        return;
    mlen = (uint8_t)(n - TAG_LEN - 2);
    if (crc16_ccitt_false(res->pkt, (size_t)n - 2) !=
        (((uint16_t)res->pkt[n - 2] << 8) | res->pkt[n - 1]))
        return;
    res->dropped = 0;
    res->type = res->pkt[1];
    res->seq = get32(&res->pkt[2]);
    res->body_len = (uint8_t)(mlen - PKT_HDR);
    /* Step 2. */
    if (res->pkt[0] != PROTO_VERSION) {
        res->status = ST_MALFORMED;
        return;
    }
    /* Step 3: PAIR is tagged with the all-zero key, everything else with the band's key. */
    if (res->type == T_PAIR)
        tag_with_key(NULL, res->pkt, mlen, tag);
    else
        tag_cached(b, res->pkt, mlen, tag);
    if (!tag_equal(tag, &res->pkt[mlen])) {
        res->status = ST_BAD_TAG;
        return;
    }
    /* Step 4. */
    if (res->type != T_GOAL && res->type != T_CLEAR && res->type != T_PING &&
        res->type != T_TEST && res->type != T_PAIR) {
        res->status = ST_UNKNOWN_TYPE;
        return;
    }
    if (!body_len_ok(res->type, res->body_len)) {
        res->status = ST_MALFORMED;
        return;
    }
    /* Step 5: PAIR skips the replay check. */
    if (res->type == T_PAIR) {
        if (!b->pairing) {
            res->status = ST_NOT_PAIRING;
            return;
        }
        if (b->store_key)
            b->store_key(&res->pkt[PKT_HDR], res->seq);
        band_set_key(b, &res->pkt[PKT_HDR]);
        b->high_water = res->seq;
        b->last_len = 0; /* nothing equals a PAIR: a GOAL at this seq is a replay */
        res->status = ST_OK;
        res->action = ACT_PAIR;
        res->valid = 1;
        return;
    }
    /* Step 6: replay check. */
    if (res->seq == b->high_water && b->last_len == n && memcmp(b->last, res->pkt, (size_t)n) == 0) {
        res->status = ST_OK; /* retransmission: re-ACK, do not act again */
        res->valid = 1;
        return;
    }
    if (res->seq <= b->high_water) {
        res->status = ST_REPLAY;
        return;
    }
    if (b->reserve_hw)
        b->reserve_hw(res->seq);
    b->high_water = res->seq;
    /* Every non-PAIR packet of a valid body length fits in LAST_MAX. */
    memcpy(b->last, res->pkt, (size_t)n);
    b->last_len = (uint8_t)n;
    res->status = ST_OK;
    res->valid = 1;
    res->action = res->type == T_GOAL ? ACT_GOAL
                : res->type == T_CLEAR ? ACT_CLEAR
                : res->type == T_PING ? ACT_PING : ACT_TEST;
}

uint8_t proto_build_packet(uint8_t type, uint32_t seq, const uint8_t *body, uint8_t body_len,
                           const uint8_t *key, uint8_t *pkt)
{
    uint8_t mlen = (uint8_t)(PKT_HDR + body_len);
    uint16_t crc;
    if (body_len > PKT_MAX - PKT_MIN)
        return 0;
    pkt[0] = PROTO_VERSION;
    pkt[1] = type;
    put32(&pkt[2], seq);
    if (body_len)
        memcpy(&pkt[PKT_HDR], body, body_len);
    tag_with_key(key, pkt, mlen, &pkt[mlen]);
    crc = crc16_ccitt_false(pkt, (size_t)mlen + TAG_LEN);
    pkt[mlen + TAG_LEN] = (uint8_t)(crc >> 8);
    pkt[mlen + TAG_LEN + 1] = (uint8_t)crc;
    return (uint8_t)(mlen + TAG_LEN + 2);
}

uint8_t proto_build_frame(uint8_t type, uint32_t seq, const uint8_t *body, uint8_t body_len,
                          const uint8_t *key, uint8_t *wire)
{
    uint8_t pkt[PKT_MAX];
    uint8_t n = proto_build_packet(type, seq, body, body_len, key, pkt);
    size_t w;
    if (!n)
        return 0;
    w = cobs_encode(pkt, n, wire);
    wire[w] = 0;
    return (uint8_t)(w + 1);
}

int proto_parse_frame(const uint8_t *chunk, uint8_t len, const uint8_t *key, uint8_t *type,
                      uint32_t *seq, uint8_t *body, uint8_t *body_len)
{
    uint8_t pkt[PKT_MAX], tag[TAG_LEN];
    int n = cobs_decode(chunk, len, pkt, PKT_MAX);
    uint8_t mlen;
    if (n < PKT_MIN)
        return -1;
    mlen = (uint8_t)(n - TAG_LEN - 2);
    if (crc16_ccitt_false(pkt, (size_t)n - 2) != (((uint16_t)pkt[n - 2] << 8) | pkt[n - 1]))
        return -1;
    if (pkt[0] != PROTO_VERSION)
        return -1;
    *type = pkt[1];
    *seq = get32(&pkt[2]);
    *body_len = (uint8_t)(mlen - PKT_HDR);
    memcpy(body, &pkt[PKT_HDR], *body_len);
    tag_with_key(key, pkt, mlen, tag);
    return tag_equal(tag, &pkt[mlen]) ? 0 : 1;
}

uint8_t band_build_ack(band_t *b, const band_result_t *res, uint8_t *wire)
{
    uint8_t body[ACK_BODY], pkt[ACK_PKT_LEN];
    uint8_t mlen = PKT_HDR + ACK_BODY;
    uint16_t crc;
    uint32_t next;
    size_t w;
    if (res->dropped)
        return 0;
    /* Saturates like the software band: 2^32 ACKs never come, a wrap would reuse seqs. */
    next = b->tx_seq == 0xFFFFFFFFUL ? b->tx_seq : b->tx_seq + 1;
    if (b->reserve_tx)
        b->reserve_tx(next);
    b->tx_seq = next;
    put32(&body[0], res->seq);
    body[4] = res->status;
    put32(&body[5], b->high_water);
    /* Same layout as proto_build_packet, but tagged from the cached key state. */
    pkt[0] = PROTO_VERSION;
    pkt[1] = T_ACK;
    put32(&pkt[2], b->tx_seq);
    memcpy(&pkt[PKT_HDR], body, ACK_BODY);
    tag_cached(b, pkt, mlen, &pkt[mlen]);
    crc = crc16_ccitt_false(pkt, (size_t)mlen + TAG_LEN);
    pkt[mlen + TAG_LEN] = (uint8_t)(crc >> 8);
    pkt[mlen + TAG_LEN + 1] = (uint8_t)crc;
    w = cobs_encode(pkt, ACK_PKT_LEN, wire);
    wire[w] = 0;
    return (uint8_t)(w + 1);
}
