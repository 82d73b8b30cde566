# Wristband firmware for the ATmega328P (Arduino Uno/Nano) at 16 MHz.
#   make                    -> build/band.elf, build/band.hex (9600 baud), prints avr-size
#   make BAUD=115200 BUILD=build/115200
#   make BENCH=1 BUILD=build/bench   (PB1 high around every BLAKE2s tag, for cycle counting)
#   make selftest           -> build/selftest.elf: the C checks on the AVR itself (prints on UART)
MCU ?= atmega328p
F_CPU ?= 16000000UL
BAUD ?= 9600
BUILD ?= build
BENCH ?=

CC = avr-gcc
OBJCOPY = avr-objcopy
SIZE = avr-size
CFLAGS = -mmcu=$(MCU) -DF_CPU=$(F_CPU) -DBAUD=$(BAUD) -Os -std=gnu99 -Wall -Wextra \
	-ffunction-sections -fdata-sections -fno-strict-aliasing $(if $(BENCH),-DBAND_BENCH=1)
LDFLAGS = -mmcu=$(MCU) -Wl,--gc-sections
SRCS = main.c protocol.c blake2s.c cobs.c crc16.c
OBJS = $(SRCS:%.c=$(BUILD)/%.o)
HDRS = $(wildcard *.h)

.PHONY: all size clean flash selftest FORCE

all: $(BUILD)/band.hex size

# Rebuild when the flags change (e.g. another BAUD into the same BUILD directory).
$(BUILD)/.flags: FORCE | $(BUILD)
	@echo '$(CFLAGS)' | cmp -s - $@ || echo '$(CFLAGS)' > $@

$(BUILD)/%.o: %.c $(HDRS) Makefile $(BUILD)/.flags | $(BUILD)
	$(CC) $(CFLAGS) -c $< -o $@

# BLAKE2s is the hot path (one compression per tag): -O2 is faster and here even smaller.
$(BUILD)/blake2s.o: CFLAGS += -O2

$(BUILD)/band.elf: $(OBJS)
	$(CC) $(LDFLAGS) $(OBJS) -o $@

# Test image, 115200 baud, run in simavr by the tests; never flashed to a band.
selftest: $(BUILD)/selftest.elf

$(BUILD)/selftest.o: selftest.c $(HDRS) Makefile $(BUILD)/.flags | $(BUILD)
	$(CC) $(CFLAGS) -UBAUD -DBAUD=115200 -c $< -o $@

$(BUILD)/selftest.elf: $(BUILD)/selftest.o $(filter-out $(BUILD)/main.o,$(OBJS))
	$(CC) $(LDFLAGS) $^ -o $@

$(BUILD)/band.hex: $(BUILD)/band.elf
	$(OBJCOPY) -O ihex -R .eeprom $< $@

$(BUILD):
	mkdir -p $@

size: $(BUILD)/band.elf
	$(SIZE) $<

flash: $(BUILD)/band.hex
	avrdude -c arduino -p m328p -P $(or $(PORT),/dev/ttyACM0) -b 115200 -U flash:w:$<

clean:
	rm -rf build
