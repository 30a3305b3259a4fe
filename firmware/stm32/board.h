/*
 * The STM32F405 board: build settings, pin table, register addresses.
 *
 * Raw register addresses from the STM32F405 reference manual (RM0090); no vendor headers.
 *
 * Build settings (each a -D from firmware/Makefile, with the default below):
 *
 *   STEPS_PER_RAD        drive steps per radian of the MOTOR shaft: full steps per turn times
 *                        the driver's microstepping, over 2 pi (200 * 16 / 2 pi = 509.3)
 *   GEAR_RATIO           motor turns per prism-stage turn (1 for a direct drive)
 *   DIR_INVERT_1/_2      1 turns axis 1/2 the other way (wiring or mounting reversed)
 *   ENABLE_ACTIVE_LOW    1 for drivers whose ENABLE input is active low (A4988, DRV8825, TMC)
 *   MAX_VELOCITY         hardware maximum of a stage [rad/s] reported in IDENTITY
 *   MAX_ACCELERATION     hardware maximum [rad/s^2]
 *   COUNTS_PER_TURN      the resolution positions are reported at (STATUS counts_per_turn)
 *   STEP_TICK_HZ         rate of the step generator's interrupt: at most one step per axis
 *                        every two ticks, so the highest step rate is STEP_TICK_HZ / 2
 *   ENCODER              1 reads a quadrature encoder per axis (TIM3, TIM4 in encoder mode)
 *   ENCODER_COUNTS_PER_TURN  encoder counts (4x the lines) per STAGE turn
 *   HSE_HZ               the board's crystal: 8 MHz (the PLL settings below assume it)
 *
 * RISLEY_QEMU (make qemu) builds for QEMU's netduinoplus2 model.  Every difference from the
 * chip's build, and nothing else:
 *   1. TICK_HZ: QEMU's TIM2-5 count at a fixed 1 GHz whatever the bus clock; on the chip
 *      TIM2/TIM5 count at 84 MHz (APB1 42 MHz, times 2 for timers).  Every timer rate in the
 *      firmware derives from TICK_HZ, including BOOT_TICK_HZ (the 16 MHz HSI before the PLL
 *      runs, 1 GHz in QEMU) that bounds the clock set-up's waits.
 *   2. The device_id: the chip's 96-bit unique ID at 0x1FFF7A10 in hex; QEMU does not map
 *      that address (reading it is a BusFault), so the QEMU build reports QEMU_DEVICE_ID.
 *   3. USART_TXE_ALWAYS: QEMU 7.2's USART writes each byte at once and keeps TXE set, so the
 *      QEMU build does not read SR before each byte it sends (in QEMU each SR read wakes
 *      QEMU's I/O thread; the chip's build waits for TXE per byte).
 * The same code runs the clock set-up (in QEMU RCC reads 0, so every ready-bit wait runs to
 * its bound and the set-up reports CLOCK_FAILED: harmless there, nothing depends on it), the
 * GPIO writes (ignored by QEMU) and the step generator (its outputs go nowhere in QEMU).
 */
#ifndef RISLEY_BOARD_H
#define RISLEY_BOARD_H

#include <stddef.h>
#include <stdint.h>

/* ---- build settings ------------------------------------------------------------------- */
#ifndef STEPS_PER_RAD
#define STEPS_PER_RAD 509.29581789406507 /* 200 full steps x 16 microsteps per motor turn */
#endif
#ifndef GEAR_RATIO
#define GEAR_RATIO 1.0
#endif
#ifndef DIR_INVERT_1
#define DIR_INVERT_1 0
#endif
#ifndef DIR_INVERT_2
#define DIR_INVERT_2 0
#endif
#ifndef ENABLE_ACTIVE_LOW
#define ENABLE_ACTIVE_LOW 1
#endif
#ifndef MAX_VELOCITY
#define MAX_VELOCITY 2.6179938779914944 /* 150 deg/s, as the emulator's default */
#endif
#ifndef MAX_ACCELERATION
#define MAX_ACCELERATION 52.35987755982988 /* 3000 deg/s^2 */
#endif
#ifndef COUNTS_PER_TURN
#define COUNTS_PER_TURN 65536u
#endif
#ifndef STEP_TICK_HZ
#define STEP_TICK_HZ 40000u
#endif
#ifndef ENCODER
#define ENCODER 0
#endif
#ifndef ENCODER_COUNTS_PER_TURN
#define ENCODER_COUNTS_PER_TURN 4096u
#endif
#ifndef HSE_HZ
#define HSE_HZ 8000000u
#endif
/* The stage angles [rad] the firmware calls its power-up position (STATUS reports them until
 * the stages move); the steps and encoders count from there.  An open-loop stage has no
 * absolute zero: this names where it stands at power-up (a homed or marked position). */
#ifndef INITIAL_POSITION_1
#define INITIAL_POSITION_1 0.0
#endif
#ifndef INITIAL_POSITION_2
#define INITIAL_POSITION_2 0.0
#endif
#define UART_BAUD 1000000u

#ifdef RISLEY_QEMU
#define TICK_HZ 1000000000u      /* QEMU's timers: a fixed 1 GHz */
#define BOOT_TICK_HZ 1000000000u /* the same before the clock set-up */
#define QEMU_DEVICE_ID "risley qemu-netduinoplus2"
#define USART_TXE_ALWAYS 1       /* QEMU 7.2's USART: TXE always set, writes synchronous */
#else
#define USART_TXE_ALWAYS 0
#define TICK_HZ 84000000u    /* TIM2/TIM5 on APB1 (42 MHz) x 2 */
#define BOOT_TICK_HZ 16000000u /* HSI, before the PLL */
#endif
#define CPU_HZ 168000000u
#define APB2_HZ 84000000u /* USART1's clock */

/* ---- pin table ------------------------------------------------------------------------- */
/*
 * signal                  pin    mode
 * axis 1 STEP             PC0    output
 * axis 1 DIR              PC1    output
 * axis 1 ENABLE           PC2    output
 * axis 2 STEP             PC3    output
 * axis 2 DIR              PC4    output
 * axis 2 ENABLE           PC5    output
 * axis 1 encoder A / B    PA6 / PA7   AF2, TIM3 CH1 / CH2 (ENCODER=1)
 * axis 2 encoder A / B    PB6 / PB7   AF2, TIM4 CH1 / CH2 (ENCODER=1)
 * USART1 TX               PA9    AF7  -> the USB-serial adapter's RX
 * USART1 RX               PA10   AF7  <- the USB-serial adapter's TX
 * Timers: TIM5 free-running time base, TIM2 step generator, TIM3/TIM4 encoders.
 */
typedef struct {
    uint32_t port; /* GPIOx base */
    uint8_t pin;
} pin_t;

#define PIN(port, n) ((pin_t){(port), (n)})
#define GPIOA 0x40020000u
#define GPIOB 0x40020400u
#define GPIOC 0x40020800u

#define PIN_STEP_1 PIN(GPIOC, 0)
#define PIN_DIR_1 PIN(GPIOC, 1)
#define PIN_EN_1 PIN(GPIOC, 2)
#define PIN_STEP_2 PIN(GPIOC, 3)
#define PIN_DIR_2 PIN(GPIOC, 4)
#define PIN_EN_2 PIN(GPIOC, 5)
#define PIN_ENC1_A PIN(GPIOA, 6)
#define PIN_ENC1_B PIN(GPIOA, 7)
#define PIN_ENC2_A PIN(GPIOB, 6)
#define PIN_ENC2_B PIN(GPIOB, 7)
#define PIN_UART_TX PIN(GPIOA, 9)
#define PIN_UART_RX PIN(GPIOA, 10)

/* ---- registers ------------------------------------------------------------------------- */
#define REG(addr) (*(volatile uint32_t *)(addr))

#define GPIO_MODER(p) REG((p) + 0x00u)
#define GPIO_OTYPER(p) REG((p) + 0x04u)
#define GPIO_OSPEEDR(p) REG((p) + 0x08u)
#define GPIO_PUPDR(p) REG((p) + 0x0Cu)
#define GPIO_IDR(p) REG((p) + 0x10u)
#define GPIO_BSRR(p) REG((p) + 0x18u)
#define GPIO_AFRL(p) REG((p) + 0x20u)
#define GPIO_AFRH(p) REG((p) + 0x24u)

#define RCC 0x40023800u
#define RCC_CR REG(RCC + 0x00u)
#define RCC_PLLCFGR REG(RCC + 0x04u)
#define RCC_CFGR REG(RCC + 0x08u)
#define RCC_AHB1ENR REG(RCC + 0x30u)
#define RCC_APB1ENR REG(RCC + 0x40u)
#define RCC_APB2ENR REG(RCC + 0x44u)
#define FLASH_ACR REG(0x40023C00u)

#define TIM2 0x40000000u
#define TIM3 0x40000400u
#define TIM4 0x40000800u
#define TIM5 0x40000C00u
#define TIM_CR1(t) REG((t) + 0x00u)
#define TIM_SMCR(t) REG((t) + 0x08u)
#define TIM_DIER(t) REG((t) + 0x0Cu)
#define TIM_SR(t) REG((t) + 0x10u)
#define TIM_CCMR1(t) REG((t) + 0x18u)
#define TIM_CCER(t) REG((t) + 0x20u)
#define TIM_CNT(t) REG((t) + 0x24u)
#define TIM_PSC(t) REG((t) + 0x28u)
#define TIM_ARR(t) REG((t) + 0x2Cu)

#define USART1 0x40011000u
#define USART_SR REG(USART1 + 0x00u)
#define USART_DR REG(USART1 + 0x04u)
#define USART_BRR REG(USART1 + 0x08u)
#define USART_CR1 REG(USART1 + 0x0Cu)
#define USART_CR2 REG(USART1 + 0x10u)
#define USART_CR3 REG(USART1 + 0x14u)
#define USART_SR_ORE (1u << 3)
#define USART_SR_RXNE (1u << 5)
#define USART_SR_TXE (1u << 7)
#define USART_CR1_RE (1u << 2)
#define USART_CR1_TE (1u << 3)
#define USART_CR1_RXNEIE (1u << 5)
#define USART_CR1_TXEIE (1u << 7)
#define USART_CR1_UE (1u << 13)

#define SCB_VTOR REG(0xE000ED08u)
#define SCB_CPACR REG(0xE000ED88u)
#define SYST_CSR REG(0xE000E010u)
#define SYST_RVR REG(0xE000E014u)
#define SYST_CVR REG(0xE000E018u)
#define NVIC_ISER(n) REG(0xE000E100u + 4u * (n))
#define NVIC_IPR8(irq) (*(volatile uint8_t *)(0xE000E400u + (irq)))

#define UID_BASE 0x1FFF7A10u

/* IRQ numbers (RM0090 table 61) */
#define IRQ_TIM2 28
#define IRQ_USART1 37

/* ---- what the board files provide ------------------------------------------------------- */
static inline void irq_disable(void) { __asm volatile("cpsid i" ::: "memory"); }
static inline void irq_enable(void) { __asm volatile("cpsie i" ::: "memory"); }
static inline void wait_for_interrupt(void) { __asm volatile("dsb\n\twfi" ::: "memory"); }

void nvic_enable(int irq, uint8_t priority);
void gpio_output(pin_t p);
void gpio_alternate(pin_t p, uint32_t af, int pull_up);
static inline void gpio_write(pin_t p, int high)
{
    GPIO_BSRR(p.port) = high ? (1u << p.pin) : (1u << (p.pin + 16u));
}

/* clock.c */
enum { CLOCK_HSE = 0, CLOCK_HSI = 1, CLOCK_FAILED = 2 };
extern volatile int clock_status; /* what the set-up reached, for a debugger */
void clock_init(void);

/* time.c: TIM5 free-running, extended to 64 bits (call at least once per 2^32 ticks:
 * 51 s on the chip, 4.3 s in QEMU; the main loop calls it every SysTick, 1 ms) */
void time_init(void);
uint64_t time_ticks(void);
double time_seconds(void);
uint32_t time_raw(void); /* the 32-bit counter, for bounded waits */

/* uart.c: USART1, RX interrupt into a ring buffer, TX from a ring buffer by TXE interrupt */
void uart_init(void);
size_t uart_read(uint8_t *buf, size_t cap);
int uart_rx_pending(void);
void uart_write(const uint8_t *data, size_t n);
extern volatile uint32_t uart_rx_overruns; /* bytes lost: ring full, or the USART's ORE */

/* steps.c: STEP/DIR/ENABLE per axis from TIM2's interrupt */
void steps_init(void);
/* Follow stage angle position [rad] moving at velocity [rad/s] from now on. */
void steps_follow(int axis, double position, double velocity);
void steps_power(int on);
int steps_busy(void); /* 1 while a step output lags its reference by a step or more */
extern volatile int64_t steps_emitted[2]; /* the output position [steps] of each axis */
extern volatile uint32_t steps_ticks;      /* TIM2 interrupts taken */

/* encoder.c (ENCODER=1) */
void encoder_init(void);
double encoder_position(int axis); /* stage angle [rad] since power-up */

/* uid.c */
const char *board_device_id(void);

#endif
