/* simavr harness for the wristband firmware.
 * Runs the ELF on a simulated ATmega328P in (about) real time, bridges USART0 to a
 * pseudo-terminal, and prints JSON lines on stdout:
 *   {"pty": "/dev/pts/N"}                                      first line
 *   {"pin": "goal_led", "port": "PB5", "level": 1, "cyc": C, "t_ms": T}
 *                                    every change of PB5 goal_led, PD3 motor, PB0 link_led, PB1 bench
 *   {"ev": "rx_end", "cyc": C, "t_ms": T}                      a 0x00 delimiter reached the AVR
 *   {"ev": "tx_start", "cyc": C, "t_ms": T}                    first byte of a band frame
 *   {"ev": "reset" | "crash", ...}
 *   {"ev": "exit", "awake": fraction of cycles not asleep, "stack": deepest stack (bytes),
 *    "record_writes": counter records written to EEPROM, "wdtcsr": watchdog register}
 * Usage: band_sim [--button] [--eeprom FILE] [--speed X] [--freq HZ] firmware.elf */
#include <errno.h>
#include <fcntl.h>
#include <poll.h>
#include <pty.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/prctl.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include "avr_eeprom.h"
#include "avr_ioport.h"
#include "avr_uart.h"
#include "sim_avr.h"
#include "sim_elf.h"
#include "sim_interrupts.h"
#include "sim_time.h"

#define EE_SIZE 1024
#define USART_RX_VECTOR 18 /* ATmega328P USART_RX_vect */

static volatile sig_atomic_t stop;
static avr_t *avr;
/* Own pty bridge instead of simavr's uart_pty part: in simavr 1.6 uart_pty stalls for good
 * when a burst of more than ~500 bytes arrives (its XON/XOFF flush never resumes). Here the
 * host's bytes are handed to the UART one per byte time, like a real wire, from this thread. */
static int pty_master = -1, pty_slave = -1;
static char pty_name[128];
static avr_irq_t *uart_in;
static uint8_t inq[1 << 16];
static unsigned inq_head, inq_tail;
static int feeding;
static uint8_t outq[1 << 16];
static unsigned outq_len;
static double freq = 16e6, speed = 1.0;
static struct timespec wall0;
static const char *ee_path;
static uint8_t ee_saved[EE_SIZE];
static void (*core_reset)(avr_t *);

/* Bytes handed to the UART but not yet taken by the RX interrupt, to know which one is 0x00. */
static uint8_t rxq[4096];
static unsigned rxq_head, rxq_tail;
static int last_tx = 0;

static avr_uart_t *uart0;

/* Cycles of one 8N1 byte (10 bit times) at the baud rate the firmware programmed (UBRR0,
 * U2X0). simavr 1.6 ignores U2X and counts 11 bits, so 115200 baud ran at 58823 there: set
 * its per-byte time right, for both directions, whenever it differs. */
static avr_cycle_count_t byte_cycles(void)
{
    unsigned ubrr = ((avr->data[0xC5] & 0x0F) << 8) | avr->data[0xC4];
    unsigned div = (avr->data[0xC0] & 0x02) ? 8 : 16;
    avr_cycle_count_t c = (avr_cycle_count_t)(10u * div * (ubrr + 1));
    if (uart0 && uart0->cycles_per_byte != c)
        uart0->cycles_per_byte = c;
    return c + c / 100; /* hand bytes over 1 % slower than the UART drains them */
}

static avr_uart_t *find_uart0(void)
{
    avr_io_t *io;
    for (io = avr->io_port; io; io = io->next)
        if (io->kind && !strcmp(io->kind, "uart") &&
            io->irq_ioctl_get == AVR_IOCTL_UART_GETIRQ('0'))
            return (avr_uart_t *)io;
    return NULL;
}

static avr_cycle_count_t feed_timer(avr_t *a, avr_cycle_count_t when, void *param)
{
    (void)a;
    (void)param;
    if (inq_head == inq_tail) {
        feeding = 0;
        return 0;
    }
    /* The pty exists before the firmware has enabled its receiver (UCSR0B.RXEN0, bit 4 of
     * 0xC1); hold the host's early bytes instead of letting the UART drop them. */
    if (!(avr->data[0xC1] & (1 << 4)))
        return when + byte_cycles();
    avr_raise_irq(uart_in, inq[inq_tail++ % sizeof inq]);
    return when + byte_cycles();
}

static void pty_flush_out(void)
{
    if (outq_len) {
        ssize_t w = write(pty_master, outq, outq_len);
        if (w > 0) {
            memmove(outq, outq + w, outq_len - (size_t)w);
            outq_len -= (unsigned)w;
        }
    }
}

/* Reads whatever the host wrote (non-blocking) and starts the byte feeder. */
static void pty_poll_in(void)
{
    uint8_t buf[512];
    ssize_t r;
    while (inq_head - inq_tail < sizeof inq - sizeof buf &&
           (r = read(pty_master, buf, sizeof buf)) > 0) {
        for (ssize_t i = 0; i < r; i++)
            inq[inq_head++ % sizeof inq] = buf[i];
    }
    if (!feeding && inq_head != inq_tail) {
        feeding = 1;
        avr_cycle_timer_register(avr, 1, feed_timer, NULL);
    }
    pty_flush_out();
}

static int pty_open(void)
{
    struct termios tio;
    if (openpty(&pty_master, &pty_slave, pty_name, NULL, NULL) < 0)
        return -1;
    /* Raw both ways; the slave stays open here so a host closing it never makes EIO. */
    tcgetattr(pty_slave, &tio);
    cfmakeraw(&tio);
    tcsetattr(pty_slave, TCSANOW, &tio);
    fcntl(pty_master, F_SETFL, fcntl(pty_master, F_GETFL) | O_NONBLOCK);
    return 0;
}

static void on_signal(int sig)
{
    (void)sig;
    stop = 1;
}

static void emit(const char *fmt_body)
{
    printf("{%s, \"cyc\": %llu, \"t_ms\": %.4f}\n", fmt_body, (unsigned long long)avr->cycle,
           (double)avr->cycle * 1000.0 / freq);
    fflush(stdout);
}

static void on_pin(struct avr_irq_t *irq, uint32_t value, void *param)
{
    static int last[4] = {-1, -1, -1, -1};
    char buf[96];
    intptr_t i = (intptr_t)param;
    /* Same names and fields as the software band's events (device/_softband.py). */
    static const char *names[4] = {"goal_led", "motor", "link_led", "bench"};
    static const char *ports[4] = {"PB5", "PD3", "PB0", "PB1"};
    (void)irq;
    value = value ? 1 : 0;
    if (last[i] == (int)value)
        return;
    /* Start at 0: all pins are low out of reset, so only real changes are reported. */
    if (last[i] == -1 && value == 0) {
        last[i] = 0;
        return;
    }
    last[i] = (int)value;
    snprintf(buf, sizeof buf, "\"pin\": \"%s\", \"port\": \"%s\", \"level\": %u", names[i],
             ports[i], value);
    emit(buf);
}

static void on_uart_in(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq;
    (void)param;
    /* The UART drops bytes while the receiver is off (UCSR0B.RXEN0, bit 4 of 0xC1). */
    if (!(avr->data[0xC1] & (1 << 4)))
        return;
    if (rxq_head - rxq_tail < sizeof rxq)
        rxq[rxq_head++ % sizeof rxq] = (uint8_t)value;
}

static void on_rx_pending(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq;
    (void)param;
    if (!value || rxq_head == rxq_tail)
        return;
    if (rxq[rxq_tail++ % sizeof rxq] == 0)
        emit("\"ev\": \"rx_end\"");
}

static void on_uart_out(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq;
    (void)param;
    if (last_tx == 0)
        emit("\"ev\": \"tx_start\"");
    last_tx = (int)(value & 0xFF);
    if (outq_len < sizeof outq)
        outq[outq_len++] = (uint8_t)value; /* a host that never reads loses the excess */
    pty_flush_out();
}

static void on_reset(avr_t *a)
{
    emit("\"ev\": \"reset\"");
    rxq_head = rxq_tail = 0;
    last_tx = 0;
    if (core_reset)
        core_reset(a);
}

static void count_record_writes(void);

static double wall_now(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)(t.tv_sec - wall0.tv_sec) + (double)(t.tv_nsec - wall0.tv_nsec) * 1e-9;
}

/* Sleeps until wall time catches up with simulated time: real time without drift. */
static void pace(avr_cycle_count_t cycle)
{
    static double last_io;
    double now = wall_now(), ahead = (double)cycle / freq / speed - now;
    if (ahead > 0.0002) {
        /* Wait on the pty, so host bytes are picked up at once rather than after the nap. */
        struct pollfd pfd = {.fd = pty_master, .events = POLLIN};
        int ms = (int)(ahead * 1000.0);
        if (ms == 0) {
            struct timespec d = {0, (long)(ahead * 1e9)};
            nanosleep(&d, NULL);
        } else {
            poll(&pfd, 1, ms);
        }
    } else if (now - last_io < 0.0002) {
        return; /* behind real time: no syscall per wake-up, at most one per 0.2 ms */
    }
    last_io = now;
    count_record_writes();
    byte_cycles(); /* keeps simavr's per-byte time right once the firmware set the baud */
    pty_poll_in();
}

static avr_cycle_count_t slept_cycles;
static unsigned heap_start;
static unsigned rec_writes; /* updates of the firmware's counter record A (EEPROM 0x40..0x49) */
static uint8_t rec_shadow[10];

static uint16_t crc_ccitt(const uint8_t *p, unsigned n)
{
    uint16_t crc = 0xFFFF;
    while (n--) {
        crc ^= (uint16_t)(*p++) << 8;
        for (int b = 0; b < 8; b++)
            crc = (crc & 0x8000) ? (uint16_t)((crc << 1) ^ 0x1021) : (uint16_t)(crc << 1);
    }
    return crc;
}

/* Counts completed records (valid CRC, new content), not the bytes of one being written. */
static void count_record_writes(void)
{
    avr_eeprom_desc_t d = {.ee = NULL, .offset = 0x40, .size = sizeof rec_shadow};
    avr_ioctl(avr, AVR_IOCTL_EEPROM_GET, &d);
    if (d.ee && memcmp(d.ee, rec_shadow, sizeof rec_shadow) &&
        crc_ccitt(d.ee, 8) == ((d.ee[8] << 8) | d.ee[9])) {
        memcpy(rec_shadow, d.ee, sizeof rec_shadow);
        rec_writes++;
    }
}

/* Deepest stack use: the firmware paints free RAM with 0xAA at boot (main.c, stack_paint). */
static unsigned stack_used(void)
{
    unsigned a, top = avr->ramend;
    for (a = heap_start; a <= top && avr->data[a] == 0xAA; a++)
        ;
    return top + 1 - a;
}

static void rt_sleep(avr_t *a, avr_cycle_count_t how_long)
{
    static avr_cycle_count_t next_check;
    slept_cycles += how_long + 1;
    /* simavr sleeps in slices of at most 1000 cycles: look at the clock every 0.1 ms only. */
    if (a->cycle + how_long < next_check)
        return;
    next_check = a->cycle + how_long + (avr_cycle_count_t)(freq * speed / 10000.0);
    pace(a->cycle + how_long);
}

static void ee_io(int save)
{
    avr_eeprom_desc_t d = {.ee = NULL, .offset = 0, .size = EE_SIZE};
    if (!ee_path)
        return;
    if (save) {
        char tmp[4096];
        FILE *f;
        avr_ioctl(avr, AVR_IOCTL_EEPROM_GET, &d);
        if (!d.ee || memcmp(d.ee, ee_saved, EE_SIZE) == 0)
            return;
        /* Write-then-rename so a killed harness never leaves half a file. */
        snprintf(tmp, sizeof tmp, "%s.tmp", ee_path);
        f = fopen(tmp, "wb");
        if (!f || fwrite(d.ee, 1, EE_SIZE, f) != EE_SIZE || fclose(f) != 0) {
            fprintf(stderr, "band_sim: cannot write %s: %s\n", tmp, strerror(errno));
            return;
        }
        rename(tmp, ee_path);
        memcpy(ee_saved, d.ee, EE_SIZE);
    } else {
        FILE *f = fopen(ee_path, "rb");
        memset(ee_saved, 0xFF, EE_SIZE); /* erased EEPROM reads 0xFF */
        if (f) {
            if (fread(ee_saved, 1, EE_SIZE, f) != EE_SIZE)
                memset(ee_saved, 0xFF, EE_SIZE);
            fclose(f);
        }
        d.ee = ee_saved;
        avr_ioctl(avr, AVR_IOCTL_EEPROM_SET, &d);
    }
}

static void watch_pin(char port, int bit, intptr_t idx)
{
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ(port), bit), on_pin,
                            (void *)idx);
}

int main(int argc, char **argv)
{
    /* sim_elf.h's struct grows with ELF_SYMBOLS; spare room keeps us safe either way. */
    static union {
        elf_firmware_t f;
        char pad[sizeof(elf_firmware_t) + 4096];
    } fw;
    const char *elf = NULL;
    int button = 0, i, saved_stdout, rc = 0, log_level = 0;
    unsigned long iter = 0;
    double last_save = 0;

    for (i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--button"))
            button = 1;
        else if (!strcmp(argv[i], "--eeprom") && i + 1 < argc)
            ee_path = argv[++i];
        else if (!strcmp(argv[i], "--speed") && i + 1 < argc)
            speed = atof(argv[++i]);
        else if (!strcmp(argv[i], "--log") && i + 1 < argc)
            log_level = atoi(argv[++i]);
        else if (!strcmp(argv[i], "--freq") && i + 1 < argc)
            freq = atof(argv[++i]);
        else if (argv[i][0] != '-' && !elf)
            elf = argv[i];
        else {
            fprintf(stderr, "usage: band_sim [--button] [--eeprom FILE] [--speed X] FIRMWARE.elf\n");
            return 2;
        }
    }
    if (!elf || speed <= 0) {
        fprintf(stderr, "usage: band_sim [--button] [--eeprom FILE] [--speed X] FIRMWARE.elf\n");
        return 2;
    }
    prctl(PR_SET_PDEATHSIG, SIGTERM); /* never outlive the test that started us */
    signal(SIGTERM, on_signal);
    signal(SIGINT, on_signal);
    signal(SIGHUP, on_signal);

    /* libsimavr and uart_pty chat on stdout; keep stdout for our JSON only. */
    fflush(stdout);
    saved_stdout = dup(1);
    dup2(2, 1);
    if (elf_read_firmware(elf, &fw.f) != 0) {
        dup2(saved_stdout, 1);
        fprintf(stderr, "band_sim: cannot read firmware %s\n", elf);
        return 2;
    }
    avr = avr_make_mcu_by_name(fw.f.mmcu[0] ? fw.f.mmcu : "atmega328p");
    if (!avr) {
        dup2(saved_stdout, 1);
        fprintf(stderr, "band_sim: unknown MCU\n");
        return 2;
    }
    avr_init(avr);
    avr->frequency = (uint32_t)freq;
    avr_load_firmware(avr, &fw.f);
    heap_start = 0x100 + fw.f.datasize + fw.f.bsssize; /* ATmega328P SRAM starts at 0x100 */
    avr->frequency = (uint32_t)freq;
    avr->sleep = rt_sleep;
    avr->log = log_level; /* simavr's own log (stderr/stdout): --log 3 to debug */
    ee_io(0);
    memcpy(rec_shadow, ee_saved + 0x40, sizeof rec_shadow);

    if (pty_open() < 0) {
        dup2(saved_stdout, 1);
        fprintf(stderr, "band_sim: openpty failed: %s\n", strerror(errno));
        return 2;
    }
    {
        uint32_t f = 0;
        avr_ioctl(avr, AVR_IOCTL_UART_GET_FLAGS('0'), &f);
        f &= ~AVR_UART_FLAG_STDIO; /* binary frames, not console text */
        avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS('0'), &f);
    }
    uart_in = avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT);
    uart0 = find_uart0();
    fflush(stdout);
    dup2(saved_stdout, 1);
    close(saved_stdout);

    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT),
                            on_uart_in, NULL);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT),
                            on_uart_out, NULL);
    avr_irq_register_notify(avr_get_interrupt_irq(avr, USART_RX_VECTOR) + AVR_INT_IRQ_PENDING,
                            on_rx_pending, NULL);
    watch_pin('B', 5, 0);
    watch_pin('D', 3, 1);
    watch_pin('B', 0, 2);
    watch_pin('B', 1, 3);
    /* The button as an external pull on PD2: simavr lets the firmware's internal pull-up
     * override a plain IRQ, but not an "external" level. */
    {
        avr_ioport_external_t ext = {.name = 'D', .mask = 1 << 2, .value = button ? 0 : 1 << 2};
        avr_ioctl(avr, AVR_IOCTL_IOPORT_SET_EXTERNAL('D'), &ext);
        avr_raise_irq(avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('D'), 2), button ? 0 : 1);
    }
    core_reset = avr->reset;
    avr->reset = on_reset;

    printf("{\"pty\": \"%s\", \"button\": %d, \"freq\": %.0f}\n", pty_name, button, freq);
    fflush(stdout);

    clock_gettime(CLOCK_MONOTONIC, &wall0);
    while (!stop) {
        int state = avr_run(avr);
        if (state == cpu_Done || state == cpu_Crashed) {
            char buf[96];
            snprintf(buf, sizeof buf, "\"ev\": \"crash\", \"state\": %d, \"pc\": %u", state,
                     (unsigned)avr->pc);
            emit(buf);
            rc = 3;
            break;
        }
        /* Busy code also has to stay near real time, not only sleeps. */
        if ((++iter & 0x3FF) == 0) {
            double w;
            pace(avr->cycle);
            w = wall_now();
            if (w - last_save > 0.05) {
                ee_io(1); /* frequent saves: a SIGKILLed harness loses at most 50 ms */
                last_save = w;
            }
        }
    }
    ee_io(1);
    {
        char buf[160];
        snprintf(buf, sizeof buf,
                 "\"ev\": \"exit\", \"awake\": %.4f, \"stack\": %u, \"record_writes\": %u, "
                 "\"wdtcsr\": %u",
                 avr->cycle ? 1.0 - (double)slept_cycles / (double)avr->cycle : 0.0,
                 stack_used(), rec_writes, avr->data[0x60] /* WDTCSR */);
        emit(buf); /* awake: fraction of cycles the AVR was not sleeping */
    }
    pty_flush_out();
    return rc;
}
