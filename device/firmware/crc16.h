/* CRC-16/CCITT-FALSE: poly 0x1021, init 0xFFFF, no reflection, xorout 0 (check 0x29B1). */
#ifndef KICKOPT_CRC16_H
#define KICKOPT_CRC16_H
#include <stddef.h>
#include <stdint.h>

uint16_t crc16_update(uint16_t crc, const uint8_t *data, size_t len);
uint16_t crc16_ccitt_false(const uint8_t *data, size_t len);

#endif
