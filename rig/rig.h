/* Strapdown virtual rig: shared declarations (C11, libsimavr 1.6).
 * Contract: docs/architecture.md section 3; user guide: rig/README.md. */
#ifndef RIG_H
#define RIG_H

#include <stdint.h>
#include <stddef.h>
#include <stdio.h>
#include <simavr/sim_avr.h>

#define RIG_F_CPU_HZ 16000000u

/* ---- scenario input (.rigin) ------------------------------------------ */
typedef struct {
  float gyro_dps[3];
  float accel_g[3];
  float mag_gauss[3];
  float temp_c;
  float pressure_pa;
} rig_row_t;

typedef struct {
  uint32_t row_rate_hz;
  uint32_t n_rows;
  const float *rows; /* n_rows * 11 little-endian float32 (host is LE) */
  void *map;
  size_t map_len;
} rigin_t;

int rigin_open(rigin_t *in, const char *path, char *err, size_t err_len);
void rigin_close(rigin_t *in);
/* Linear interpolation between rows at time t_s; holds the first/last row outside. */
void rigin_sample(const rigin_t *in, double t_s, rig_row_t *out);

/* ---- the rig: global context ------------------------------------------ */
struct rig;
typedef struct rig rig_t;

double rig_time_s(const rig_t *rig); /* simulated seconds since reset */
avr_t *rig_avr(rig_t *rig);
const rigin_t *rig_input(const rig_t *rig);
uint64_t rig_rand_u64(rig_t *rig); /* seeded xorshift (probabilistic faults) */

/* Cycle timers of the rig's parts. They go through this registry because simavr's
 * avr_reset() (watchdog reset) empties the timer pool, while the GY-87 parts and
 * the card keep running: the rig re-arms them after an MCU reset. */
typedef avr_cycle_count_t (*rig_timer_fn)(avr_t *avr, avr_cycle_count_t when, void *param);
void rig_timer_register(avr_cycle_count_t delay_cycles, rig_timer_fn fn, void *param);
void rig_timer_register_usec(uint32_t delay_us, rig_timer_fn fn, void *param);
void rig_timer_cancel(rig_timer_fn fn, void *param);

/* ---- I2C bus (TWI) ----------------------------------------------------- */
typedef struct i2c_dev i2c_dev_t;
struct i2c_dev {
  const char *name; /* "mpu", "mag", "baro" (fault and report names) */
  const char *part; /* "MPU-6050", "HMC5883L", ... */
  uint8_t addr7;
  void *ctx;
  /* address phase (after fault/gating checks): return 1 to ACK */
  int (*start)(i2c_dev_t *d, int is_read);
  int (*write)(i2c_dev_t *d, uint8_t byte);       /* return 1 to ACK */
  uint8_t (*read)(i2c_dev_t *d, int master_acks); /* next byte to master */
  void (*stop)(i2c_dev_t *d);                     /* STOP or repeated START */
  int (*on_bus)(i2c_dev_t *d);                    /* NULL = always; HMC/QMC: MPU bypass enabled */
  void (*power_on_reset)(i2c_dev_t *d);           /* unplug / replug: registers to defaults */
  /* statistics */
  uint64_t transactions, nacks, bytes_written, bytes_read, fault_nacks;
  /* fault state */
  int absent; /* absent from boot (never ACKs) */
};

void i2c_init(rig_t *rig);
void i2c_attach(i2c_dev_t *d);
i2c_dev_t *i2c_find(const char *name);
void i2c_report(FILE *f);
/* SDA stuck window (fault): [from, to) simulated cycles */
void i2c_set_sda_low(uint64_t from_cycle, uint64_t to_cycle);
int i2c_busy_with(const i2c_dev_t *d); /* 1 while a transaction with d is open */

/* ---- parts ------------------------------------------------------------- */
/* MPU-6050; whoami < 0 = absent. int_pin_cb drives UNO D2. */
i2c_dev_t *mpu6050_create(rig_t *rig, int whoami, double ppm);
int mpu6050_bypass_active(void); /* INT_PIN_CFG.I2C_BYPASS_EN && !USER_CTRL.I2C_MST_EN */
void mpu6050_report(FILE *f);
i2c_dev_t *hmc5883l_create(rig_t *rig);
i2c_dev_t *qmc5883l_create(rig_t *rig);
void mag_report(FILE *f);
i2c_dev_t *bmp180_create(rig_t *rig);
void bmp180_report(FILE *f);

/* BMP180 datasheet compensation (BST-BMP180-DS000 section 3.5), exposed for the
 * worked-example self test. Returns temperature in 0.1 degC and pressure in Pa. */
typedef struct {
  int16_t ac1, ac2, ac3;
  uint16_t ac4, ac5, ac6;
  int16_t b1, b2, mb, mc, md;
} bmp180_calib_t;
extern const bmp180_calib_t bmp180_datasheet_calib;
void bmp180_compensate(const bmp180_calib_t *c, int32_t ut, int32_t up, int oss, int32_t *t_c10,
                       int32_t *p_pa);
void bmp180_invert(const bmp180_calib_t *c, double temp_c, double pressure_pa, int oss, int32_t *ut,
                   int32_t *up);

/* ---- SD card on SPI ---------------------------------------------------- */
typedef struct {
  const char *image_path;  /* NULL = no card */
  uint32_t busy_us;        /* typical write busy after a data block */
  int64_t capacity_blocks; /* < 0 = from image size */
} sd_config_t;
int sd_init(rig_t *rig, const sd_config_t *cfg, char *err, size_t err_len);
void sd_fault_stall(double at_s, double ms);
void sd_fault_remove(double at_s);
void sd_fault_write_error(double at_s, int count);
void sd_report(FILE *f);
void sd_close(void);

/* ---- pins, UART -------------------------------------------------------- */
int pins_init(rig_t *rig, const char *path, char *err, size_t err_len);
void pins_set_int(int level);   /* MPU INT -> D2 */
void pins_set_button(int down); /* stop button on D9 (--fault button@T+MS) */
void pins_reset(void);          /* pin state after an MCU reset */
void pins_finish(uint64_t end_cycle);
void pins_report(FILE *f, uint64_t end_cycle);

int uart_init(rig_t *rig, const char *out_path, const char *in_path, char *err, size_t err_len);
void uart_finish(void);
void uart_report(FILE *f);
int uart_rx_enabled(void);   /* UCSR0B.RXEN0 */
void uart_inject(uint8_t b); /* a byte from the host's port, now */

/* ---- the host's serial port: pty, real-time pacing, DTR auto-reset (port.c) ---- */
int port_init(rig_t *rig, const char *link, int reset_on_open, double boot_ms, char *err, size_t err_len);
int port_active(void);
void port_tx(uint8_t b);
void port_poll_reset(void);    /* main loop, between avr_run calls */
int port_stop_requested(void); /* SIGTERM / SIGINT seen */
void port_finish(void);
void port_report(FILE *f);

/* ---- faults ------------------------------------------------------------ */
int faults_add(const char *spec, char *err, size_t err_len);
int faults_apply(rig_t *rig, char *err, size_t err_len); /* after parts exist */
int fault_i2c_nack(i2c_dev_t *d, uint64_t cycle);        /* 1 = fault forces NACK now */
uint64_t faults_power_cut_cycle(void);                   /* UINT64_MAX = none */
int faults_sd_absent(void);
int64_t faults_sd_capacity(void); /* sd-full:BLOCKS, -1 = none */
void faults_report(FILE *f);
void faults_note_applied(const char *kind, const char *dev);

/* ---- JSON helpers ------------------------------------------------------ */
void json_str(FILE *f, const char *s);

double pins_busy_fraction(uint64_t end_cycle);
uint64_t pins_led_transitions(void);
int pins_cs_level(void);

#endif
