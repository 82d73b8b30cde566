/* COBS (Consistent Overhead Byte Stuffing), byte-compatible with Python's `cobs` package. */
#ifndef KICKOPT_COBS_H
#define KICKOPT_COBS_H
#include <stddef.h>
#include <stdint.h>

/* Encodes len bytes into out (needs len + len/254 + 1 bytes); returns the encoded length.
 * No trailing 0x00 is written. */
size_t cobs_encode(const uint8_t *in, size_t len, uint8_t *out);

/* Decodes one frame (without its 0x00 delimiter) into out (capacity cap).
 * Returns the decoded length, or -1 on malformed input or overflow. */
int cobs_decode(const uint8_t *in, size_t len, uint8_t *out, size_t cap);

#endif
