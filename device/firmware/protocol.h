/* Wire format v1 (DESIGN.md "Wristband device") and the band's receive state machine.
 * Plain C99 without AVR headers, so the same code is unit-tested on the host. */
#ifndef KICKOPT_PROTOCOL_H
#define KICKOPT_PROTOCOL_H
#include <stddef.h>
#include <stdint.h>

#define PROTO_VERSION 0x01
#define T_GOAL 0x01
#define T_CLEAR 0x02
#define T_PING 0x03
#define T_TEST 0x04
#define T_PAIR 0x10
#define T_ACK 0x81

#define PKT_HDR 6  /* version, type, seq u32 LE */
#define TAG_LEN 16
#define KEY_LEN 32
#define PKT_MIN (PKT_HDR + TAG_LEN + 2)
#define PKT_MAX 64
#define RX_CHUNK_MAX 66            /* COBS of a 64-byte packet is 65 bytes */
#define ACK_BODY 9
#define ACK_PKT_LEN (PKT_HDR + ACK_BODY + TAG_LEN + 2)
#define WIRE_MAX (PKT_MAX + PKT_MAX / 254 + 2)
#define LAST_MAX 40 /* largest packet the replay check keeps (GOAL: 34; PAIR is not kept) */

enum { ST_OK = 0, ST_BAD_TAG, ST_REPLAY, ST_UNKNOWN_TYPE, ST_MALFORMED, ST_NOT_PAIRING };
enum { ACT_NONE = 0, ACT_GOAL, ACT_CLEAR, ACT_PING, ACT_TEST, ACT_PAIR };

typedef struct band band_t;

typedef struct {
    uint8_t dropped; /* 1: no ACK at all (bad COBS, length or CRC) */
    uint8_t status;  /* ACK status */
    uint8_t action;  /* what the firmware must do (ACT_*) */
    uint8_t valid;   /* tag-checked and accepted or retransmitted: feeds the link LED */
    uint8_t type;
    uint32_t seq;
    uint8_t body_len;
    const uint8_t *pkt; /* decoded packet (in the chunk's buffer); body at pkt + PKT_HDR */
} band_result_t;

struct band {
    uint8_t key[KEY_LEN];
    uint32_t kh[8];          /* BLAKE2s state after the key block, cached per key */
    uint32_t high_water;
    uint32_t tx_seq;         /* seq of the last ACK sent */
    uint8_t last[LAST_MAX];  /* last accepted packet, for retransmission detection */
    uint8_t last_len;
    uint8_t pairing;         /* pairing button held at power-up */
    uint8_t rx[RX_CHUNK_MAX];
    uint8_t rx_len;
    uint8_t rx_skip;         /* chunk overflowed: discard until the next 0x00 */
    /* Hooks, NULL = none. reserve_* run before a new value is used, so the firmware can make
     * the EEPROM reservation durable first; store_key runs before a PAIR is acknowledged. */
    void (*reserve_hw)(uint32_t value);
    void (*reserve_tx)(uint32_t value);
    void (*store_key)(const uint8_t *key, uint32_t high_water);
};

/* key NULL: the all-zero key (an unpaired band). */
void band_init(band_t *b, const uint8_t *key, uint32_t high_water, uint32_t tx_seq,
               uint8_t pairing);
void band_set_key(band_t *b, const uint8_t *key);
/* Feeds one received byte; returns 1 when a complete chunk is in b->rx / b->rx_len
 * (then call band_handle_chunk and band_rx_clear). */
int band_rx_byte(band_t *b, uint8_t byte);
void band_rx_clear(band_t *b);
/* Runs the contract's steps 1-6 on one 0x00-delimited chunk (without the delimiter).
 * The chunk is COBS-decoded in place (saves 64 bytes of RAM) and res->pkt points into it. */
void band_handle_chunk(band_t *b, uint8_t *chunk, uint8_t len, band_result_t *res);
/* Builds the ACK for res into wire (WIRE_MAX bytes, 0x00 included); returns its length,
 * 0 when res was dropped. Advances the band's transmit counter. */
uint8_t band_build_ack(band_t *b, const band_result_t *res, uint8_t *wire);

/* Builds packet + COBS + 0x00 for any frame; returns the wire length, 0 if too long. */
uint8_t proto_build_frame(uint8_t type, uint32_t seq, const uint8_t *body, uint8_t body_len,
                          const uint8_t *key, uint8_t *wire);
/* Builds only the packet (no COBS); returns its length, 0 if too long. */
uint8_t proto_build_packet(uint8_t type, uint32_t seq, const uint8_t *body, uint8_t body_len,
                           const uint8_t *key, uint8_t *pkt);
/* Parses one chunk (no delimiter) as the host would: returns -1 dropped, 1 bad tag, 0 ok.
 * On 0 or 1 the fields are filled; body must hold PKT_MAX bytes. */
int proto_parse_frame(const uint8_t *chunk, uint8_t len, const uint8_t *key, uint8_t *type,
                      uint32_t *seq, uint8_t *body, uint8_t *body_len);

#endif
