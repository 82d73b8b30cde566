#include "blake2s.h"
#include <string.h>

#ifdef __AVR__
#include <avr/pgmspace.h>
#define SIGMA(r, i) pgm_read_byte(&sigma[r][i])
#define IV(i) pgm_read_dword(&iv[i])
#else
#define PROGMEM
#define SIGMA(r, i) (sigma[r][i])
#define IV(i) (iv[i])
#endif

#if defined(__AVR__) || (defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__)
#define B2S_LITTLE_ENDIAN 1
#endif

/* In flash on the AVR: RAM is the scarcer budget (1 KB for everything). */
static const uint32_t iv[8] PROGMEM = {
    0x6A09E667UL, 0xBB67AE85UL, 0x3C6EF372UL, 0xA54FF53AUL,
    0x510E527FUL, 0x9B05688CUL, 0x1F83D9ABUL, 0x5BE0CD19UL,
};

/* Nibble-packed would save 80 bytes of flash but cost cycles in the hot loop. */
static const uint8_t sigma[10][16] PROGMEM = {
    {0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15},
    {14, 10, 4, 8, 9, 15, 13, 6, 1, 12, 0, 2, 11, 7, 5, 3},
    {11, 8, 12, 0, 5, 2, 15, 13, 10, 14, 3, 6, 7, 1, 9, 4},
    {7, 9, 3, 1, 13, 12, 11, 14, 2, 6, 5, 10, 4, 0, 15, 8},
    {9, 0, 5, 7, 2, 4, 10, 15, 14, 1, 11, 12, 6, 8, 3, 13},
    {2, 12, 6, 10, 0, 11, 8, 3, 4, 13, 7, 5, 15, 14, 1, 9},
    {12, 5, 1, 15, 14, 13, 4, 10, 0, 7, 6, 3, 9, 2, 8, 11},
    {13, 11, 7, 14, 12, 1, 3, 9, 5, 0, 15, 4, 8, 6, 2, 10},
    {6, 15, 14, 9, 11, 3, 0, 8, 12, 2, 13, 7, 1, 4, 10, 5},
    {10, 2, 8, 4, 7, 6, 1, 5, 15, 11, 9, 14, 3, 12, 13, 0},
};

/* Constant rotations only: on the AVR a variable 32-bit rotate is a bit-by-bit loop, and
 * 16/8-bit rotations are plain byte moves; avr-gcc turns `x << 28` into a 28-step loop, so
 * the 1-bit rotations are written in assembly there. */
#define ROTR16(x) (((x) >> 16) | ((x) << 16))
#define ROTR8(x) (((x) >> 8) | ((x) << 24))
#ifdef __AVR__
static inline uint32_t rotr1(uint32_t x)
{
    __asm__("bst %A0, 0\n\tlsr %D0\n\tror %C0\n\tror %B0\n\tror %A0\n\tbld %D0, 7"
            : "+r"(x));
    return x;
}
static inline uint32_t rotl1(uint32_t x)
{
    __asm__("lsl %A0\n\trol %B0\n\trol %C0\n\trol %D0\n\tadc %A0, __zero_reg__"
            : "+r"(x));
    return x;
}
#else
static inline uint32_t rotr1(uint32_t x) { return (x >> 1) | (x << 31); }
static inline uint32_t rotl1(uint32_t x) { return (x << 1) | (x >> 31); }
#endif
#define ROTR12(x) rotr1(rotr1(rotr1(rotr1(ROTR8(x)))))
#define ROTR7(x) rotl1(ROTR8(x))

#ifndef B2S_LITTLE_ENDIAN
static uint32_t load32(const uint8_t *p)
{
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) |
           ((uint32_t)p[3] << 24);
}
#endif

/* The G mixing function on v[a], v[b], v[c], v[d] (RFC 7693 section 3.1), on locals so the
 * compiler keeps the four words in registers. */
static void mix(uint32_t *v, uint8_t ia, uint8_t ib, uint8_t ic, uint8_t id, uint32_t x,
                uint32_t y)
{
    uint32_t a = v[ia], b = v[ib], c = v[ic], d = v[id];
    a = a + b + x;
    d ^= a;
    d = ROTR16(d);
    c = c + d;
    b ^= c;
    b = ROTR12(b);
    a = a + b + y;
    d ^= a;
    d = ROTR8(d);
    c = c + d;
    b ^= c;
    b = ROTR7(b);
    v[ia] = a;
    v[ib] = b;
    v[ic] = c;
    v[id] = d;
}

/* Column then diagonal indices of the eight G calls of a round. */
static const uint8_t gidx[8][4] PROGMEM = {
    {0, 4, 8, 12}, {1, 5, 9, 13}, {2, 6, 10, 14}, {3, 7, 11, 15},
    {0, 5, 10, 15}, {1, 6, 11, 12}, {2, 7, 8, 13}, {3, 4, 9, 14},
};

#ifdef __AVR__
#define GIDX(g, k) pgm_read_byte(&gidx[g][k])
#else
#define GIDX(g, k) (gidx[g][k])
#endif

static void compress(blake2s_ctx *ctx, uint8_t last)
{
    uint32_t v[16];
    uint8_t i, r, g;
#ifdef B2S_LITTLE_ENDIAN
    const uint32_t *m = ctx->buf.w; /* no 64-byte copy on the stack */
#else
    uint32_t m[16];
    for (i = 0; i < 16; i++)
        m[i] = load32(&ctx->buf.b[4 * i]);
#endif
    for (i = 0; i < 8; i++) {
        v[i] = ctx->h[i];
        v[i + 8] = IV(i);
    }
    v[12] ^= ctx->t[0];
    v[13] ^= ctx->t[1];
    if (last)
        v[14] = ~v[14];
    for (r = 0; r < 10; r++) {
        for (g = 0; g < 8; g++) {
            mix(v, GIDX(g, 0), GIDX(g, 1), GIDX(g, 2), GIDX(g, 3),
                m[SIGMA(r, 2 * g)], m[SIGMA(r, 2 * g + 1)]);
        }
    }
    for (i = 0; i < 8; i++)
        ctx->h[i] ^= v[i] ^ v[i + 8];
}

int blake2s_init(blake2s_ctx *ctx, uint8_t outlen, const void *key, uint8_t keylen)
{
    uint8_t i;
    if (outlen == 0 || outlen > 32 || keylen > 32)
        return -1;
    for (i = 0; i < 8; i++)
        ctx->h[i] = IV(i);
    /* Parameter block word 0: digest length, key length, fanout 1, depth 1. */
    ctx->h[0] ^= 0x01010000UL ^ ((uint32_t)keylen << 8) ^ outlen;
    ctx->t[0] = ctx->t[1] = 0;
    ctx->c = 0;
    ctx->outlen = outlen;
    memset(ctx->buf.b, 0, sizeof ctx->buf.b);
    if (keylen > 0) {
        if (key)
            memcpy(ctx->buf.b, key, keylen);
        ctx->c = 64; /* the key block is padded to a full block */
    }
    return 0;
}

void blake2s_flush_block(blake2s_ctx *ctx)
{
    if (ctx->c == 64) {
        ctx->t[0] += 64;
        if (ctx->t[0] < 64)
            ctx->t[1]++;
        compress(ctx, 0);
        ctx->c = 0;
    }
}

void blake2s_update(blake2s_ctx *ctx, const void *in, size_t inlen)
{
    const uint8_t *p = (const uint8_t *)in;
    size_t i;
    for (i = 0; i < inlen; i++) {
        blake2s_flush_block(ctx);
        ctx->buf.b[ctx->c++] = p[i];
    }
}

void blake2s_final(blake2s_ctx *ctx, void *out)
{
    uint8_t i;
    uint8_t *o = (uint8_t *)out;
    ctx->t[0] += ctx->c;
    if (ctx->t[0] < ctx->c)
        ctx->t[1]++;
    while (ctx->c < 64)
        ctx->buf.b[ctx->c++] = 0;
    compress(ctx, 1);
    for (i = 0; i < ctx->outlen; i++)
        o[i] = (uint8_t)(ctx->h[i >> 2] >> (8 * (i & 3)));
}

int blake2s(void *out, uint8_t outlen, const void *key, uint8_t keylen,
            const void *in, size_t inlen)
{
    blake2s_ctx ctx;
    if (blake2s_init(&ctx, outlen, key, keylen))
        return -1;
    blake2s_update(&ctx, in, inlen);
    blake2s_final(&ctx, out);
    return 0;
}
