# The reference firmware for the STM32F405 (docs: firmware/README.md).
#
#   make            the chip's image: build/arm/risley.{elf,bin,hex}   (same as `make arm`)
#   make qemu       the QEMU variant (netduinoplus2): build/qemu/risley.elf
#   make host       the core built and tested on the host (firmware/host/Makefile)
#   make clean
#
# The drive's settings are make variables (meaning and defaults in stm32/board.h, README.md):
#   make STEPS_PER_RAD=1018.59 GEAR_RATIO=4 DIR_INVERT_2=1
# A changed setting rebuilds everything (build/<variant>/flags records them).
# Toolchain: Debian's gcc-arm-none-eabi and libnewlib-arm-none-eabi
# (scripts/firmware_tools.sh installs them).

CROSS ?= arm-none-eabi-
CC := $(CROSS)gcc
OBJCOPY := $(CROSS)objcopy
SIZE := $(CROSS)size

# The drive's settings: their defaults are in stm32/board.h; only those given here are passed.
SETTING_NAMES := STEPS_PER_RAD GEAR_RATIO DIR_INVERT_1 DIR_INVERT_2 ENABLE_ACTIVE_LOW \
	MAX_VELOCITY MAX_ACCELERATION COUNTS_PER_TURN STEP_TICK_HZ ENCODER \
	ENCODER_COUNTS_PER_TURN HSE_HZ INITIAL_POSITION_1 INITIAL_POSITION_2
SETTINGS := $(strip $(foreach v,$(SETTING_NAMES),$(if $($(v)),-D$(v)=$($(v)))))

ARCH := -mcpu=cortex-m4 -mthumb -mfloat-abi=hard -mfpu=fpv4-sp-d16
CFLAGS := $(ARCH) -std=c11 -Wall -Wextra -Werror -O2 -g -ffreestanding -ffp-contract=off \
	-ffunction-sections -fdata-sections -Icore -Istm32 $(SETTINGS)
LDFLAGS := $(ARCH) -nostartfiles -T stm32/link.ld -Wl,--gc-sections
LDLIBS := -lm -lc -lgcc

SRC := $(wildcard stm32/*.c) $(wildcard core/*.c)
HDR := $(wildcard stm32/*.h) $(wildcard core/*.h)

.PHONY: all arm qemu host clean FORCE
all: arm

arm: build/arm/risley.elf build/arm/risley.bin build/arm/risley.hex
qemu: build/qemu/risley.elf

# One variant: its objects, flags record and image.  $(1) the name, $(2) its extra flags.
define variant
$(1)_objs := $$(SRC:%.c=build/$(1)/%.o)

# Rewritten only when the flags differ: a changed setting rebuilds the objects.
build/$(1)/flags: FORCE
	@mkdir -p $$(@D)
	@echo '$$(CFLAGS) $(2)' | cmp -s - $$@ || echo '$$(CFLAGS) $(2)' > $$@

build/$(1)/%.o: %.c $$(HDR) build/$(1)/flags
	@mkdir -p $$(@D)
	@echo '  CC    $$@'
	@$$(CC) $$(CFLAGS) $(2) -c $$< -o $$@

build/$(1)/risley.elf: $$($(1)_objs) stm32/link.ld
	@echo '  LD    $$@'
	@$$(CC) $$(LDFLAGS) -Wl,-Map=build/$(1)/risley.map $$($(1)_objs) $$(LDLIBS) -o $$@
	$$(SIZE) $$@
endef
$(eval $(call variant,arm,))
$(eval $(call variant,qemu,-DRISLEY_QEMU=1))

build/arm/risley.bin: build/arm/risley.elf
	$(OBJCOPY) -O binary $< $@

build/arm/risley.hex: build/arm/risley.elf
	$(OBJCOPY) -O ihex $< $@

host:
	$(MAKE) -C host

clean:
	rm -rf build
	$(MAKE) -C host clean
