/* simavr harness for the wristband firmware.
 * Runs the ELF on a simulated ATmega328P in (about) real time, bridges USART0 to a
 * pseudo-terminal with simavr's uart_pty part, and prints JSON lines on stdout:
 *   {"pty": "/dev/pts/N"}                                      first line
 *   {"pin": "PB5", "v": 1, "cyc": C, "t_ms": T}                every change of PB5, PD3, PB0, PB1
 *   {"ev": "rx_end", "cyc": C, "t_ms": T}                      a 0x00 delimiter reached the AVR
 *   {"ev": "tx_start", "cyc": C, "t_ms": T}                    first byte of a band frame
 *   {"ev": "reset" | "crash" | "exit", ...}
 * Usage: band_sim [--button] [--eeprom FILE] [--speed X] [--freq HZ] firmware.elf */
#include <errno.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/prctl.h>
#include <time.h>
#include <unistd.h>

#include "avr_eeprom.h"
#include "avr_ioport.h"
#include "avr_uart.h"
#include "sim_avr.h"
#include "sim_elf.h"
#include "sim_interrupts.h"
#include "uart_pty.h"

#define EE_SIZE 1024
#define USART_RX_VECTOR 18 /* ATmega328P USART_RX_vect */

static volatile sig_atomic_t stop;
static avr_t *avr;
static uart_pty_t pty;
static double freq = 16e6, speed = 1.0;
static struct timespec wall0;
static const char *ee_path;
static uint8_t ee_saved[EE_SIZE];
static void (*core_reset)(avr_t *);

/* Bytes handed to the UART but not yet taken by the RX interrupt, to know which one is 0x00. */
static uint8_t rxq[4096];
static unsigned rxq_head, rxq_tail;
static int last_tx = 0;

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
    char buf[64];
    intptr_t i = (intptr_t)param;
    static const char *names[4] = {"PB5", "PD3", "PB0", "PB1"};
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
    snprintf(buf, sizeof buf, "\"pin\": \"%s\", \"v\": %u", names[i], value);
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
}

static void on_reset(avr_t *a)
{
    emit("\"ev\": \"reset\"");
    rxq_head = rxq_tail = 0;
    last_tx = 0;
    if (core_reset)
        core_reset(a);
}

static double wall_now(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)(t.tv_sec - wall0.tv_sec) + (double)(t.tv_nsec - wall0.tv_nsec) * 1e-9;
}

/* Sleeps until wall time catches up with simulated time: real time without drift. */
static void pace(avr_cycle_count_t cycle)
{
    double ahead = (double)cycle / freq / speed - wall_now();
    if (ahead > 0.0002) {
        struct timespec d = {(time_t)ahead, (long)((ahead - (double)(time_t)ahead) * 1e9)};
        nanosleep(&d, NULL);
    }
}

static void rt_sleep(avr_t *a, avr_cycle_count_t how_long)
{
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
    int button = 0, i, saved_stdout, rc = 0;
    unsigned long iter = 0;
    double last_save = 0;

    for (i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--button"))
            button = 1;
        else if (!strcmp(argv[i], "--eeprom") && i + 1 < argc)
            ee_path = argv[++i];
        else if (!strcmp(argv[i], "--speed") && i + 1 < argc)
            speed = atof(argv[++i]);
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
    avr->frequency = (uint32_t)freq;
    avr->sleep = rt_sleep;
    avr->log = 0;
    ee_io(0);

    uart_pty_init(avr, &pty);
    uart_pty_connect(&pty, '0');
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
    /* simavr 1.6 does not model pull-ups: drive the button line from outside. */
    avr_raise_irq(avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('D'), 2), button ? 0 : 1);
    core_reset = avr->reset;
    avr->reset = on_reset;

    printf("{\"pty\": \"%s\", \"button\": %d, \"freq\": %.0f}\n", pty.pty.slavename, button, freq);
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
    emit("\"ev\": \"exit\"");
    /* No uart_pty_stop(): it prints on stdout; exiting ends its thread anyway. */
    return rc;
}
