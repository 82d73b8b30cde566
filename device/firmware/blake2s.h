/* BLAKE2s (RFC 7693) with optional key and digest length as a parameter (1..32). */
#ifndef KICKOPT_BLAKE2S_H
#define KICKOPT_BLAKE2S_H
#include <stddef.h>
#include <stdint.h>

typedef struct {
    uint32_t h[8];
    uint32_t t[2];
    union {
        uint8_t b[64];
        uint32_t w[16]; /* read as message words in place on little-endian machines */
    } buf;
    uint8_t c;      /* bytes in buf */
    uint8_t outlen; /* digest size */
} blake2s_ctx;

/* Returns 0, or -1 for outlen outside 1..32 or keylen over 32. key may be NULL with
 * keylen > 0: an all-zero key of that length, without a zero buffer in RAM. */
int blake2s_init(blake2s_ctx *ctx, uint8_t outlen, const void *key, uint8_t keylen);
void blake2s_update(blake2s_ctx *ctx, const void *in, size_t inlen);
void blake2s_final(blake2s_ctx *ctx, void *out);
/* Compresses a full buffer now (only valid if more input follows): lets a keyed state be
 * cached after the key block, so a MAC over a short message costs one compression. */
void blake2s_flush_block(blake2s_ctx *ctx);
int blake2s(void *out, uint8_t outlen, const void *key, uint8_t keylen,
            const void *in, size_t inlen);

#endif
