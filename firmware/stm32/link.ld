/* STM32F405xG: 1 MB flash at 0x08000000, 128 KB SRAM (SRAM1 112 KB + SRAM2 16 KB) at
 * 0x20000000, 64 KB CCM at 0x10000000 (core-coupled: no DMA; QEMU 7.2's netduinoplus2 does not
 * map it, so nothing is placed there by default: put data in section .ccm to use it on the
 * chip). The stack grows down from the top of SRAM. */
ENTRY(Reset_Handler)

MEMORY
{
    FLASH (rx)  : ORIGIN = 0x08000000, LENGTH = 1024K
    RAM   (rwx) : ORIGIN = 0x20000000, LENGTH = 128K
    CCM   (rw)  : ORIGIN = 0x10000000, LENGTH = 64K
}

_estack = ORIGIN(RAM) + LENGTH(RAM);
_min_stack = 8K;

SECTIONS
{
    .isr_vector :
    {
        KEEP(*(.isr_vector))
    } > FLASH

    .text :
    {
        *(.text .text.*)
        *(.rodata .rodata.*)
        . = ALIGN(4);
    } > FLASH

    .ARM.exidx :
    {
        *(.ARM.exidx* .gnu.linkonce.armexidx.*)
    } > FLASH

    .init_array :
    {
        KEEP(*(.init_array .init_array.*))
    } > FLASH

    _sidata = LOADADDR(.data);
    .data :
    {
        . = ALIGN(4);
        _sdata = .;
        *(.data .data.*)
        . = ALIGN(4);
        _edata = .;
    } > RAM AT> FLASH

    /* AT> RAM: its own load segment, so that a loader (QEMU's -kernel) writes nothing for it
     * into flash */
    .bss (NOLOAD) :
    {
        . = ALIGN(4);
        _sbss = .;
        *(.bss .bss.* COMMON)
        . = ALIGN(4);
        _ebss = .;
    } > RAM AT> RAM

    .ccm (NOLOAD) :
    {
        *(.ccm .ccm.*)
    } > CCM

    ASSERT(_estack - _ebss >= _min_stack, "less than 8 KB of SRAM left for the stack")

}
