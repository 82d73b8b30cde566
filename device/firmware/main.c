/* kickopt referee wristband: ATmega328P @ 16 MHz (Arduino Uno / Nano).
 * Pins (contract): goal LED PB5 (D13), motor PD3 (D3), link LED PB0 (D8), pairing button PD2
 * (D2, active low, read once at power-up). UART 8N1 at BAUD (default 9600). */
#include <avr/eeprom.h>
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/sleep.h>
#include <avr/wdt.h>
#include <util/atomic.h>
#include <util/delay.h>

#include "crc16.h"
#include "protocol.h"

#ifndef BAUD
#define BAUD 9600
#endif
#define BAUD_TOL 3 /* 115200 at 16 MHz is 2.1 % off (as the Uno's bootloader): fine for 8N1 */
#include <util/setbaud.h>

#define PIN_GOAL PB5
#define PIN_LINK PB0
#define PIN_MOTOR PD3
#define PIN_BUTTON PD2

#define GOAL_MS 3000
#define MOTOR_PERIOD_MS 600
#define MOTOR_ON_MS 400
#define TEST_MS 900
#define TEST_PERIOD_MS 300
#define TEST_ON_MS 150
#define LINK_SILENCE_MS 3000
#define LINK_PERIOD_MS 500
#define LINK_ON_MS 250

/* EEPROM layout. The counter record is kept twice (A then B, never both in flight), so a
 * power loss during a write leaves one valid copy that is >= every value used. */
#define EE_MAGIC ((uint8_t *)0x00)
#define EE_KEY ((uint8_t *)0x01)
#define EE_REC_A 0x40
#define EE_REC_B 0x50
#define EE_REC_LEN 10 /* hw_res u32, tx_res u32, crc16 */
#define PAIRED_MAGIC 0xA5
/* Reserve ahead: when a counter comes within RES_MARGIN of its durable mark, write
 * mark = value + RES_BLOCK + RES_MARGIN in the background, i.e. once per RES_BLOCK frames,
 * and a 3.4 ms/byte EEPROM write never sits between a GOAL and its LED/ACK. */
#define RES_BLOCK 64
#define RES_MARGIN 32

#define RING 128 /* power of two; about two full frames of backlog while a tag is checked */

static volatile uint8_t ring[RING];
static volatile uint8_t ring_head, ring_tail;
static volatile uint32_t ms;
static volatile uint8_t tx_buf[WIRE_MAX];
static volatile uint8_t tx_len, tx_pos;

static band_t band;
static band_result_t res;

static uint32_t dur_hw, dur_tx; /* reservations whose record A is complete */
static uint32_t job_hw, job_tx;
static uint8_t job_rec[EE_REC_LEN];
static uint8_t job_pos; /* 0 idle, else index + 1 of the next byte to write (A then B) */

static uint8_t link_seen;
static uint32_t link_t;

/* Paints free RAM (end of .bss up to just below the stack top) with 0xAA before main, so the
 * stack's deepest point can be read back (the simavr harness reports it as "stack").
 * .init3: SP and the zero register are set up by then, and nothing is on the stack yet. */
extern uint8_t __heap_start;
void stack_paint(void) __attribute__((naked, used, section(".init3")));
void stack_paint(void)
{
    uint8_t *p = &__heap_start;
    while (p < (uint8_t *)(RAMEND - 15))
        *p++ = 0xAA;
}

/* A watchdog reset leaves WDRF set and the watchdog running: stop it before main. */
void wdt_init(void) __attribute__((naked, used, section(".init3")));
void wdt_init(void)
{
    MCUSR = 0;
    wdt_disable();
}

ISR(TIMER0_COMPA_vect)
{
    ms++;
}

ISR(USART_RX_vect)
{
    uint8_t d = UDR0;
    uint8_t next = (uint8_t)((ring_head + 1) & (RING - 1));
    /* Full ring: drop the byte; the CRC then rejects the damaged frame. */
    if (next != ring_tail) {
        ring[ring_head] = d;
        ring_head = next;
    }
}

ISR(USART_UDRE_vect)
{
    if (tx_pos < tx_len)
        UDR0 = tx_buf[tx_pos++];
    if (tx_pos >= tx_len)
        UCSR0B &= (uint8_t)~_BV(UDRIE0);
}

static uint32_t now_ms(void)
{
    uint32_t t;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { t = ms; }
    return t;
}

static void uart_wait_idle(void)
{
    while (UCSR0B & _BV(UDRIE0))
        wdt_reset(); /* previous ACK still going out */
}

/* Sends the n bytes already in tx_buf. */
static void uart_start(uint8_t n)
{
    tx_pos = 0;
    tx_len = n;
    UCSR0B |= _BV(UDRIE0);
}

/* ---- EEPROM counter reservation ---- */

static void rec_pack(uint8_t *r, uint32_t hw, uint32_t tx)
{
    uint8_t i;
    uint16_t crc;
    for (i = 0; i < 4; i++) {
        r[i] = (uint8_t)(hw >> (8 * i));
        r[4 + i] = (uint8_t)(tx >> (8 * i));
    }
    crc = crc16_ccitt_false(r, 8);
    r[8] = (uint8_t)(crc >> 8);
    r[9] = (uint8_t)crc;
}

static uint8_t rec_load(uint16_t addr, uint32_t *hw, uint32_t *tx)
{
    uint8_t r[EE_REC_LEN], i;
    eeprom_read_block(r, (const void *)addr, EE_REC_LEN);
    if (crc16_ccitt_false(r, 8) != (((uint16_t)r[8] << 8) | r[9]))
        return 0;
    *hw = *tx = 0;
    for (i = 0; i < 4; i++) {
        *hw |= (uint32_t)r[i] << (8 * i);
        *tx |= (uint32_t)r[4 + i] << (8 * i);
    }
    return 1;
}

/* Advances the background record write by at most one byte (never blocks). */
static void ee_poll(void)
{
    uint8_t idx;
    if (!job_pos || !eeprom_is_ready())
        return;
    idx = (uint8_t)(job_pos - 1);
    if (idx == EE_REC_LEN) { /* record A fully written: its values are durable now */
        dur_hw = job_hw;
        dur_tx = job_tx;
    }
    if (idx == 2 * EE_REC_LEN) {
        job_pos = 0;
        return;
    }
    if (idx < EE_REC_LEN)
        eeprom_update_byte((uint8_t *)(EE_REC_A + idx), job_rec[idx]);
    else
        eeprom_update_byte((uint8_t *)(EE_REC_B + idx - EE_REC_LEN), job_rec[idx - EE_REC_LEN]);
    job_pos++;
}

static void ee_start(uint32_t hw, uint32_t tx)
{
    job_hw = hw;
    job_tx = tx;
    rec_pack(job_rec, hw, tx);
    job_pos = 1;
}

static void ee_wait(uint8_t until_durable)
{
    while (job_pos && (!until_durable || job_pos <= EE_REC_LEN + 1)) {
        wdt_reset();
        ee_poll();
    }
}

/* Saturating: seqs go up to 0xFFFFFFFF (a vector uses 0xFFFFFFFE) and a wrapped mark would
 * look smaller than the value it must cover. */
static __attribute__((noinline)) uint32_t sat_add(uint32_t a, uint8_t b)
{
    uint32_t r = a + b;
    return r < a ? 0xFFFFFFFFUL : r;
}

static uint32_t next_mark(uint32_t v, uint32_t mark)
{
    return sat_add(v, RES_BLOCK) > mark ? sat_add(v, RES_BLOCK + RES_MARGIN) : mark;
}

/* Makes hw and tx durable before they are used, and schedules the next block early. */
static void reserve(uint32_t hw, uint32_t tx)
{
    if (hw > dur_hw || tx > dur_tx) {
        ee_wait(0);
        if (hw > dur_hw || tx > dur_tx) {
            ee_start(next_mark(hw, dur_hw), next_mark(tx, dur_tx));
            ee_wait(1);
        }
    }
    if (!job_pos && (sat_add(hw, RES_MARGIN) > dur_hw || sat_add(tx, RES_MARGIN) > dur_tx))
        ee_start(next_mark(hw, dur_hw), next_mark(tx, dur_tx));
}

static void reserve_hw(uint32_t v)
{
    reserve(v, sat_add(band.tx_seq, 1));
}

static void reserve_tx(uint32_t v)
{
    reserve(band.high_water, v);
}

/* PAIR: the only writer of the key. The high-water mark may go down here, so the record is
 * rewritten synchronously rather than through reserve(). */
static void store_key(const uint8_t *key, uint32_t hw)
{
    ee_wait(0);
    eeprom_update_byte(EE_MAGIC, 0xFF); /* a torn key write leaves the band unpaired */
    eeprom_update_block(key, EE_KEY, KEY_LEN);
    eeprom_update_byte(EE_MAGIC, PAIRED_MAGIC);
    ee_start(sat_add(hw, RES_BLOCK + RES_MARGIN), next_mark(sat_add(band.tx_seq, 1), dur_tx));
    ee_wait(0);
}

/* ---- outputs ---- */

/* Each output runs one program at a time, as in the software band: GOAL gives the goal LED
 * and the motor the goal program, TEST gives the selected outputs the blink program (so it
 * replaces a goal on them), CLEAR stops both programs of LED and motor. */
enum { P_NONE = 0, P_GOAL, P_TEST };

typedef struct {
    uint8_t prog;
    uint32_t t0;
} program_t;

static program_t led_p, motor_p, link_p; /* link_p only ever runs P_TEST */

/* Level of a program at now; ends it when done. motor: the goal program pulses. */
static uint8_t run(program_t *p, uint32_t now, uint8_t motor)
{
    uint32_t dt = now - p->t0;
    if (p->prog == P_GOAL) {
        if (dt < GOAL_MS)
            return motor ? (dt % MOTOR_PERIOD_MS) < MOTOR_ON_MS : 1;
    } else if (p->prog == P_TEST) {
        if (dt < TEST_MS)
            return (dt % TEST_PERIOD_MS) < TEST_ON_MS;
    }
    p->prog = P_NONE;
    return 0;
}

static void outputs(uint32_t now)
{
    uint8_t led = run(&led_p, now, 0), motor = run(&motor_p, now, 1), link;
    if (link_p.prog) {
        link = run(&link_p, now, 0);
    } else if (!link_seen) {
        link = (now % LINK_PERIOD_MS) < LINK_ON_MS;
    } else if (now - link_t >= LINK_SILENCE_MS) {
        link = ((now - link_t - LINK_SILENCE_MS) % LINK_PERIOD_MS) < LINK_ON_MS;
    } else {
        link = 0;
    }
    if (led)
        PORTB |= _BV(PIN_GOAL);
    else
        PORTB &= (uint8_t)~_BV(PIN_GOAL);
    if (link)
        PORTB |= _BV(PIN_LINK);
    else
        PORTB &= (uint8_t)~_BV(PIN_LINK);
    if (motor)
        PORTD |= _BV(PIN_MOTOR);
    else
        PORTD &= (uint8_t)~_BV(PIN_MOTOR);
}

static void start(program_t *p, uint8_t prog, uint32_t now)
{
    p->prog = prog;
    p->t0 = now;
}

static void handle_chunk(void)
{
    uint32_t now;
    band_handle_chunk(&band, band.rx, band.rx_len, &res);
    if (res.dropped)
        return;
    now = now_ms();
    if (res.valid) {
        link_seen = 1;
        link_t = now;
    }
    if (res.action == ACT_GOAL) {
        start(&led_p, P_GOAL, now);
        start(&motor_p, P_GOAL, now);
    } else if (res.action == ACT_CLEAR) {
        led_p.prog = motor_p.prog = P_NONE;
    } else if (res.action == ACT_TEST) {
        uint8_t m = res.pkt[PKT_HDR] & 7;
        if (!m)
            m = 7; /* no known bit set: all three */
        if (m & 1)
            start(&led_p, P_TEST, now);
        if (m & 2)
            start(&motor_p, P_TEST, now);
        if (m & 4)
            start(&link_p, P_TEST, now);
    }
    outputs(now); /* LED and motor on before the ACK is even built */
    uart_wait_idle();
    /* Built straight into the transmit buffer: no second 36-byte copy on the stack. */
    uart_start(band_build_ack(&band, &res, (uint8_t *)tx_buf));
}

int main(void)
{
    uint8_t key[KEY_LEN] = {0};
    uint8_t pairing;
    uint32_t hw = 0, tx = 0, last_tick = 0;

    /* INT0/INT1 stay disabled; edge mode only because simavr 1.6 polls the pins of
     * level-mode external interrupts every few cycles, which costs a host core. */
    EICRA = _BV(ISC01) | _BV(ISC11);
    DDRB = _BV(PIN_GOAL) | _BV(PIN_LINK);
    DDRD = _BV(PIN_MOTOR);
    PORTD = _BV(PIN_BUTTON); /* pull-up on the button */
    _delay_us(50);           /* let the pull-up settle before the one read */
    pairing = !(PIND & _BV(PIN_BUTTON));

    if (eeprom_read_byte(EE_MAGIC) == PAIRED_MAGIC)
        eeprom_read_block(key, EE_KEY, KEY_LEN);
    if (!rec_load(EE_REC_A, &hw, &tx))
        rec_load(EE_REC_B, &hw, &tx);
    /* Resume from the reservation: seqs up to it may have been used before the power loss. */
    dur_hw = hw;
    dur_tx = tx;
    band_init(&band, key, hw, tx, pairing);
    band.reserve_hw = reserve_hw;
    band.reserve_tx = reserve_tx;
    band.store_key = store_key;
    ee_start(next_mark(hw, hw), next_mark(sat_add(tx, 1), tx));

    UBRR0H = UBRRH_VALUE;
    UBRR0L = UBRRL_VALUE;
#if USE_2X
    UCSR0A = _BV(U2X0);
#else
    UCSR0A = 0;
#endif
    UCSR0C = _BV(UCSZ01) | _BV(UCSZ00);
    UCSR0B = _BV(RXEN0) | _BV(TXEN0) | _BV(RXCIE0);

    TCCR0A = _BV(WGM01); /* CTC, 16 MHz / 64 / 250 = 1 kHz */
    OCR0A = 249;
    TIMSK0 = _BV(OCIE0A);
    TCCR0B = _BV(CS01) | _BV(CS00);

    wdt_enable(WDTO_500MS);
    set_sleep_mode(SLEEP_MODE_IDLE);
    sei();

    for (;;) {
        uint32_t now;
        wdt_reset();
        ee_poll();
        while (ring_tail != ring_head) {
            uint8_t b = ring[ring_tail];
            ring_tail = (uint8_t)((ring_tail + 1) & (RING - 1));
            if (band_rx_byte(&band, b)) {
                handle_chunk();
                band_rx_clear(&band);
            }
        }
        now = now_ms();
        if (now != last_tick) {
            last_tick = now;
            outputs(now);
        }
        cli();
        if (ring_tail == ring_head && now_ms() == last_tick) {
            /* sei; sleep is atomic on AVR: a byte arriving in between still wakes us. */
            sleep_enable();
            sei();
            sleep_cpu();
            sleep_disable();
        }
        sei();
    }
}
