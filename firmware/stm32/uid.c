/*
 * The device_id of IDENTITY: "risley " and the chip's 96-bit unique ID (RM0090 39.1, the
 * words at 0x1FFF7A10, 0x1FFF7A14, 0x1FFF7A18) as 24 hex digits, word by word in address
 * order: 31 characters, unique per chip.  QEMU does not map the unique ID (a read is a
 * BusFault), so the QEMU build reports the fixed QEMU_DEVICE_ID of board.h instead.
 */
#include "board.h"

#ifdef RISLEY_QEMU
const char *board_device_id(void) { return QEMU_DEVICE_ID; }
#else
static char id[7 + 24 + 1] = "risley ";

const char *board_device_id(void)
{
    static const char hex[] = "0123456789ABCDEF";
    char *out = id + 7;
    for (int w = 0; w < 3; w++) {
        uint32_t word = REG(UID_BASE + 4u * (uint32_t)w);
        for (int shift = 28; shift >= 0; shift -= 4) {
            *out++ = hex[(word >> shift) & 0xFu];
        }
    }
    *out = '\0';
    return id;
}
#endif
