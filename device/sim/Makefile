# simavr harness: build/band_sim (libsimavr; its own pty bridge, see band_sim.c).
BUILD ?= build
PKGS = simavr
CFLAGS ?= -O2 -g -Wall -Wextra -std=gnu99
SIMAVR_CFLAGS := $(shell pkg-config --cflags $(PKGS) 2>/dev/null) -I/usr/include/simavr -I/usr/include/simavr/parts
SIMAVR_LIBS := $(shell pkg-config --libs $(PKGS) 2>/dev/null || echo -lsimavr) -lelf -lutil -lpthread

.PHONY: all clean

all: $(BUILD)/band_sim

$(BUILD)/band_sim: band_sim.c Makefile | $(BUILD)
	$(CC) $(CFLAGS) $(SIMAVR_CFLAGS) $< -o $@ $(SIMAVR_LIBS)

$(BUILD):
	mkdir -p $@

clean:
	rm -rf build
