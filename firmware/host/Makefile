# The firmware core (firmware/core) built for the host, with the session runner that
# test/firmware/test_firmware_core.py compares against risley_core.hardware.device.Device.
#   make -C firmware/host             ->  firmware/host/build/device_session
#   make -C firmware/host O=/tmp/x    ->  /tmp/x/device_session
# -ffp-contract=off: no fused multiply-add, so every double operation rounds as Python's does
# (already the default of -std=c11; stated for compilers and dialects where it is not).
CC ?= cc
CFLAGS = -std=c11 -Wall -Wextra -Werror -O2 -ffp-contract=off
O ?= build
CORE := ../core
SRCS := $(CORE)/protocol.c $(CORE)/motion.c $(CORE)/device.c device_session.c
HDRS := $(CORE)/protocol.h $(CORE)/motion.h $(CORE)/device.h

.PHONY: all clean
all: $(O)/device_session

$(O)/device_session: $(SRCS) $(HDRS) Makefile
	@mkdir -p $(O)
	$(CC) $(CFLAGS) -I$(CORE) -o $@ $(SRCS) -lm

clean:
	rm -rf build
