// sd_acq: portable acquisition bookkeeping for the firmware (docs/firmware.md).
// No I/O here: the Arduino glue reads the sensors and feeds the numbers in, so every
// decision (how many FIFO packets to read, which sample index they get, how many samples
// were lost, when the magnetometer / barometer / a failed sensor is due) is testable on
// the host with fakes (tests/native/test_acq). The BMP180's own arithmetic (calibration
// words, compensation) is sd_bmp180; the static calibration is sd_calib.
//
// Sample indices count MPU-6050 sample-clock ticks (1 kHz / (1 + SMPLRT_DIV), register map
// rev 4.2 §4.2), never loop iterations: the firmware counts data-ready edges on D2
// ("produced") and packets taken out of the FIFO; a jump means samples were lost and is
// counted, never hidden.
#ifndef SD_ACQ_H
#define SD_ACQ_H
#include <stdint.h>

#define SD_ACQ_FIFO_BYTES   1024u  // MPU-6050 FIFO size (product spec rev 3.4 §7.17)
#define SD_ACQ_PACKET_BYTES 12u    // accel xyz + gyro xyz, 2 bytes each, big endian
#define SD_ACQ_FIFO_PACKETS (SD_ACQ_FIFO_BYTES / SD_ACQ_PACKET_BYTES)  // 85 (1020 bytes)

// Event bits accumulated until the firmware copies them into a data block header.
enum {
  SD_ACQ_EV_OVERFLOW = 0x01,    // FIFO overflowed (or reached 1024 bytes); FIFO was reset
  SD_ACQ_EV_LOST = 0x02,        // the sample index jumped (samples lost)
  SD_ACQ_EV_LOST_BOUND = 0x04,  // lost count is a lower bound (no data-ready count to check)
  SD_ACQ_EV_RESYNC = 0x08       // index re-derived from the data-ready count after a reset
};

enum sd_acq_action_t {
  SD_ACQ_NONE = 0,       // nothing to read yet
  SD_ACQ_READ = 1,       // read sd_acq_t::pending packets, calling sd_acq_take() for each
  SD_ACQ_RESET_FIFO = 2  // reset the FIFO (USER_CTRL.FIFO_RESET) then call sd_acq_fifo_was_reset()
};

struct sd_acq_t {
  uint32_t next_index;     // sample index of the oldest packet still in the FIFO
  uint32_t lost_samples;   // cumulative samples lost (FIFO overflow, sensor reset...)
  uint16_t overflows;      // cumulative FIFO overflow events
  uint16_t pending;        // packets the current drain may still take
  uint16_t reset_packets;  // packets discarded by the last FIFO reset
  uint8_t synced;          // 0 until next_index is known (start, after a FIFO reset)
  uint8_t started;         // 1 once the first index was assigned
  uint8_t events;          // SD_ACQ_EV_* since the last sd_acq_take_events()
};

void sd_acq_init(sd_acq_t *a);

// Decide what to do with the FIFO. fifo_bytes: FIFO_COUNT register; overflow: INT_STATUS
// FIFO_OFLOW_INT bit; produced: number of data-ready edges counted since the first FIFO
// reset (read right after FIFO_COUNT), produced_valid: 0 when the INT line is not usable.
// The data-ready count may be one ahead or behind the FIFO (race between the two reads);
// differences of more than one sample are counted as lost.
sd_acq_action_t sd_acq_on_fifo_count(sd_acq_t *a, uint16_t fifo_bytes, uint8_t overflow, uint32_t produced,
                                     uint8_t produced_valid);
// After SD_ACQ_RESET_FIFO: the packets that were in the FIFO are gone; the lost samples
// are settled on the next read (from the data-ready count, or as a lower bound without it).
void sd_acq_fifo_was_reset(sd_acq_t *a);
// The MPU came back after an outage (dropped, maybe power-cycled, re-initialised) and its
// FIFO restarted empty at restart_us. The sensor clock ran meanwhile (an unplugged part
// would have): the sample ticks between the last sample taken (time last_us; the FIFO
// start when none was taken yet) and the restart, rounded to whole periods, are counted
// as lost ("never drop silently"), the index advances by them and the first record after
// the gap is flagged. Returns the index the first sample after the restart gets (the
// glue reloads its data-ready counter with it, so the next read re-anchors on it).
uint32_t sd_acq_outage(sd_acq_t *a, uint32_t last_us, uint32_t restart_us, uint16_t period_us);
// Index of the packet just read (call once per packet of an SD_ACQ_READ).
uint32_t sd_acq_take(sd_acq_t *a);
uint8_t sd_acq_take_events(sd_acq_t *a);

// ---- one FIFO poll of the glue: when, which indices, which times ----
// The FIFO is polled (FIFO_COUNT read) when it is due: with the data-ready line, once
// `batch` edges arrived since the last poll or `batch` sample periods passed without
// them (a stalled MPU is noticed); without the line, once per sample period.
uint8_t sd_acq_poll_due(uint8_t int_ok, uint32_t edges_since_poll, uint32_t since_poll_us, uint16_t period_us,
                        uint8_t batch);
// The data-ready line is taken as dead when no edge was ever counted although the FIFO
// holds 4 packets or more (the glue then polls once per period and stamps with its clock).
uint8_t sd_acq_int_dead(uint32_t produced, uint16_t fifo_bytes);
// sd_acq_on_fifo_count for a FIFO_COUNT read between two snapshots of the data-ready
// counter (produced_before, produced_after; overflow is not read). Sample indices are
// (re)anchored only from a count that no data-ready edge straddled: while not synced and
// the snapshots differ, the count and the counter may describe different instants, so
// nothing happens (SD_ACQ_NONE) and the next poll tries again.
sd_acq_action_t sd_acq_on_fifo_poll(sd_acq_t *a, uint16_t fifo_bytes, uint32_t produced_before,
                                    uint32_t produced_after, uint8_t produced_valid);
// Time of every packet of one drain (call right after an SD_ACQ_READ, before any
// sd_acq_take): the newest packet in the FIFO was sampled at the latest data-ready edge
// (edge_us; its index produced - 1), or without the line at now_us (its index the last
// pending one); older packets one nominal period apart on the sensor clock.
struct sd_acq_stamp_t {
  uint32_t newest_index;
  uint32_t newest_us;
};
void sd_acq_stamp(const sd_acq_t *a, sd_acq_stamp_t *s, uint8_t int_ok, uint32_t produced, uint32_t edge_us,
                  uint32_t now_us);
uint32_t sd_acq_sample_us(const sd_acq_stamp_t *s, uint32_t index, uint16_t period_us);

// ---- rate divider: "every k-th sample" for non-integer k (Bresenham, sensor clock) ----
// due every time the sum of slow_hz over samples passes sample_hz: 75 Hz magnetometer on a
// 250 Hz sample clock -> due on 3 or 4 sample intervals, exactly 75 per 250 samples.
struct sd_acq_divider_t {
  uint16_t slow_hz;
  uint16_t sample_hz;
  uint16_t acc;
};
void sd_acq_divider_init(sd_acq_divider_t *d, uint16_t slow_hz, uint16_t sample_hz);
uint8_t sd_acq_divider_tick(sd_acq_divider_t *d);  // call once per sample; 1 when due

// ---- deadlines on the MCU microsecond clock (wrap-safe) ----
static inline uint8_t sd_acq_due(uint32_t now_us, uint32_t deadline_us) {
  return (int32_t)(now_us - deadline_us) >= 0 ? 1 : 0;
}

// ---- sensor health: missing/failing sensors are retried and picked up again ----
// A sensor that just dropped out is retried after SD_ACQ_RETRY_FIRST_US, then with the
// interval doubling up to SD_ACQ_RETRY_US (20, 40, 80, 160, 320, 500, 500 ... ms): a 50 ms
// bus fault costs ~60 ms of MPU samples, well inside the 340 ms FIFO. Absent at boot:
// every SD_ACQ_RETRY_US.
enum {
  SD_ACQ_HEALTH_FAILS_TO_DROP = 3,
  SD_ACQ_RETRY_US = 500000UL,
  SD_ACQ_RETRY_FIRST_US = 20000UL,
  SD_ACQ_RETRY_BACKOFF_MAX = 5
};
struct sd_acq_health_t {
  uint8_t present;    // 1 while the sensor answers
  uint8_t fails;      // consecutive failed transfers
  uint8_t backoff;    // retries since the drop (interval FIRST << backoff, capped)
  uint16_t errors;    // cumulative failed transfers (status)
  uint32_t retry_us;  // next re-detection attempt while absent
};
void sd_acq_health_init(sd_acq_health_t *h, uint8_t present, uint32_t now_us);
// Record a transfer outcome; returns 1 when the sensor has just been declared absent.
uint8_t sd_acq_health_result(sd_acq_health_t *h, uint8_t ok, uint32_t now_us);
// While absent: 1 when a re-detection should be tried now (re-arms the next try).
uint8_t sd_acq_health_retry_due(sd_acq_health_t *h, uint32_t now_us);
void sd_acq_health_found(sd_acq_health_t *h);

// ---- BMP180 conversion sequencer (datasheet BST-BMP180-DS000-09 §3.3) ----
// Temperature and pressure conversions interleaved, one step per call, never waiting:
// START_T -> (4.5 ms) -> READ_T + START_P -> (oss conversion time) -> READ_P + START_T ...
enum sd_acq_baro_action_t {
  SD_ACQ_BARO_NONE = 0,
  SD_ACQ_BARO_START_T = 1,  // write 0x2E to 0xF4
  SD_ACQ_BARO_READ_T = 2,   // read UT (0xF6..0xF7), then start pressure
  SD_ACQ_BARO_READ_P = 3    // read UP (0xF6..0xF8), then start temperature
};
struct sd_acq_baro_t {
  uint8_t state;  // next action when due
  uint8_t oss;    // oversampling setting 0..3
  uint32_t due_us;
};
void sd_acq_baro_init(sd_acq_baro_t *b, uint8_t oss, uint32_t now_us);
sd_acq_baro_action_t sd_acq_baro_poll(sd_acq_baro_t *b, uint32_t now_us);
// The glue reports completion of the action returned by poll (ok=0: bus error -> restart).
void sd_acq_baro_done(sd_acq_baro_t *b, uint8_t ok, uint32_t now_us);
uint32_t sd_acq_baro_conv_us(uint8_t oss);  // pressure conversion time + margin

#endif
