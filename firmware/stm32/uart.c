/*
 * USART1 at 1 Mbaud, 8N1, no flow control: PA9 TX, PA10 RX (AF7).
 *
 * Received bytes go from the RX interrupt into a ring buffer that the main loop drains;
 * replies go into a TX ring buffer that the TXE interrupt empties.  Nothing busy-waits on the
 * USART's status: the main loop sleeps in WFI (busy-waiting also starves QEMU's own I/O).
 * QEMU ignores BRR and drops received bytes unless UE, RE and TE are all set.
 */
#include "board.h"

#define RX_SIZE 1024u /* powers of two */
#define TX_SIZE 2048u

static volatile uint8_t rx_buf[RX_SIZE];
static volatile uint32_t rx_head, rx_tail; /* head: the ISR's; tail: the main loop's */
static volatile uint8_t tx_buf[TX_SIZE];
static volatile uint32_t tx_head, tx_tail; /* head: the main loop's; tail: the ISR's */
volatile uint32_t uart_rx_overruns;
#define CR1_ON (USART_CR1_UE | USART_CR1_TE | USART_CR1_RE | USART_CR1_RXNEIE)
/* CR1's TXEIE as last written: the interrupt tests this, not the register (in QEMU every
 * device register access takes QEMU's global lock, shared with its I/O thread) */
static volatile uint32_t tx_irq;

void uart_init(void)
{
    RCC_AHB1ENR |= 1u << 0;  /* GPIOA */
    RCC_APB2ENR |= 1u << 4;  /* USART1 */
    (void)RCC_APB2ENR;
    gpio_alternate(PIN_UART_TX, 7u, 0);
    gpio_alternate(PIN_UART_RX, 7u, 1); /* pull-up: an unplugged adapter reads idle */
    USART_CR1 = 0u;
    USART_CR2 = 0u; /* 1 stop bit */
    USART_CR3 = 0u; /* no RTS/CTS */
    /* oversampling by 16: BRR = f / baud (mantissa and 4-bit fraction); 84 MHz / 1 Mbaud =
     * 84 = 5.25 x 16, exact */
    USART_BRR = (APB2_HZ + UART_BAUD / 2u) / UART_BAUD;
    USART_CR1 = CR1_ON;
    nvic_enable(IRQ_USART1, 1); /* above the step generator: a lost byte costs a frame */
}

/* Write what the USART takes now; leave TXEIE on while bytes remain.  Called with interrupts
 * off, or from the interrupt.  On the chip TXE clears with each byte, so this writes one and
 * the TXE interrupt the rest.  QEMU 7.2's USART model raises its interrupt for RXNE only, never
 * for TXE (its TXE bit is always set), so there this writes every byte at once: with TX left
 * to the TXE interrupt alone, each reply came out only when the next byte was received. */
static void tx_pump(void)
{
#if USART_TXE_ALWAYS
    /* QEMU: TXE is always set, so SR is not read per byte (each read wakes QEMU's I/O
     * thread: 40 % of the wake-ups of a SETPOINT stream) */
    while (tx_tail != tx_head) {
#else
    while ((USART_SR & USART_SR_TXE) && tx_tail != tx_head) {
#endif
        USART_DR = tx_buf[tx_tail % TX_SIZE];
        tx_tail = tx_tail + 1u;
    }
    uint32_t want = tx_tail != tx_head ? USART_CR1_TXEIE : 0u;
    if (want != tx_irq) { /* CR1 is written on a change only, and never read back */
        tx_irq = want;
        USART_CR1 = CR1_ON | want;
    }
}

/* One byte per interrupt: SR is read once and DR once.  On the chip a byte that came in
 * meanwhile keeps RXNE set and the interrupt is taken again at once; in QEMU every read of SR
 * or DR wakes QEMU's I/O thread (the model calls qemu_chr_fe_accept_input), so a second SR
 * read per byte, which never found another byte there (the model holds one), cost host CPU. */
void USART1_IRQHandler(void)
{
    uint32_t sr = USART_SR;
    if (sr & (USART_SR_RXNE | USART_SR_ORE)) {
        uint8_t byte = (uint8_t)USART_DR; /* reading SR then DR clears RXNE and ORE */
        if (sr & USART_SR_ORE) {
            uart_rx_overruns++;
        }
        uint32_t head = rx_head;
        if (head - rx_tail < RX_SIZE) {
            rx_buf[head % RX_SIZE] = byte;
            rx_head = head + 1u;
        } else {
            uart_rx_overruns++;
        }
    }
    if (tx_irq) {
        tx_pump();
    }
}

int uart_rx_pending(void) { return rx_head != rx_tail; }

size_t uart_read(uint8_t *buf, size_t cap)
{
    size_t n = 0;
    uint32_t tail = rx_tail, head = rx_head;
    while (n < cap && tail != head) {
        buf[n++] = rx_buf[tail % RX_SIZE];
        tail++;
    }
    rx_tail = tail;
    return n;
}

void uart_write(const uint8_t *data, size_t n)
{
    for (size_t i = 0; i < n; i++) {
        while (tx_head - tx_tail >= TX_SIZE) { /* full: let the TXE interrupt drain it */
            irq_disable();
            tx_pump();
            if (tx_head - tx_tail >= TX_SIZE) {
                wait_for_interrupt(); /* woken by TXE (pending, taken at the irq_enable) */
            }
            irq_enable();
        }
        tx_buf[tx_head % TX_SIZE] = data[i];
        tx_head = tx_head + 1u; /* only this loop writes tx_head */
    }
    irq_disable();
    tx_pump();
    irq_enable();
}
