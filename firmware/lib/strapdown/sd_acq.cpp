// sd_acq: acquisition bookkeeping (see sd_acq.h, docs/firmware.md).
#include "sd_acq.h"
#include <string.h>
#include "sd_flash.h"

void sd_acq_init(sd_acq_t *a) { memset(a, 0, sizeof(*a)); }  // index 0, nothing lost, not synced

__attribute__((noinline)) static void acq_lose(sd_acq_t *a, uint32_t n, uint8_t ev) {
  a->lost_samples += n;
  a->next_index += n;
  a->events |= (uint8_t)(SD_ACQ_EV_LOST | ev);
}

sd_acq_action_t sd_acq_on_fifo_count(sd_acq_t *a, uint16_t fifo_bytes, uint8_t overflow, uint32_t produced,
                                     uint8_t produced_valid) {
  const uint16_t n = (uint16_t)(fifo_bytes / SD_ACQ_PACKET_BYTES);
  a->pending = 0;
  // The FIFO writes whole packets; 1024 is not a multiple of 12, so once more than 85
  // packets were written the oldest bytes are overwritten and the packet boundaries are
  // lost (register map §4.30 FIFO_OFLOW_INT): only a reset recovers alignment.
  if (overflow || fifo_bytes > SD_ACQ_FIFO_PACKETS * SD_ACQ_PACKET_BYTES) {
    if (a->overflows != 0xFFFFu) a->overflows++;
    a->events |= SD_ACQ_EV_OVERFLOW;
    a->reset_packets = n > SD_ACQ_FIFO_PACKETS ? (uint16_t)SD_ACQ_FIFO_PACKETS : n;
    return SD_ACQ_RESET_FIFO;
  }
  if (n == 0) return SD_ACQ_NONE;
  const uint32_t est_first = produced - n;  // index of the oldest packet per INT count
  if (!a->synced) {
    if (!a->started) {
      // first data: the edge counter was zeroed with the first FIFO reset; a race of one
      // sample may make the estimate -1
      a->next_index = (produced_valid && (int32_t)est_first > 0) ? est_first : 0;
      a->started = 1;
    } else if (produced_valid) {
      const int32_t d = (int32_t)(est_first - a->next_index);
      if (d > 0)
        acq_lose(a, (uint32_t)d, SD_ACQ_EV_RESYNC);
      else
        a->events |= SD_ACQ_EV_RESYNC;
    } else {
      // no data-ready count: the discarded packets plus at least the one overwritten
      acq_lose(a, (uint32_t)a->reset_packets + 1u, SD_ACQ_EV_LOST_BOUND);
    }
    a->synced = 1;
  } else if (produced_valid) {
    const int32_t d = (int32_t)(est_first - a->next_index);
    if (d > 1) acq_lose(a, (uint32_t)d, 0);  // +-1: race between FIFO_COUNT and INT count
  }
  a->pending = n;
  return SD_ACQ_READ;
}

void sd_acq_fifo_was_reset(sd_acq_t *a) {
  a->synced = 0;
  a->pending = 0;
}

uint32_t sd_acq_outage(sd_acq_t *a, uint32_t last_us, uint32_t restart_us, uint16_t period_us) {
  // index next_index - 1 was sampled at last_us (the FIFO start: "index -1" before the
  // first sample); ticks every period_us until the restart are gone
  a->started = 1;
  a->synced = 0;
  if (period_us) {
    const uint32_t n = ((restart_us - last_us) + (period_us >> 1)) / period_us;
    if (n) acq_lose(a, n, SD_ACQ_EV_RESYNC);
  }
  return a->next_index;
}

uint32_t sd_acq_take(sd_acq_t *a) {
  if (a->pending) a->pending--;
  return a->next_index++;
}

uint8_t sd_acq_take_events(sd_acq_t *a) {
  const uint8_t e = a->events;
  a->events = 0;
  return e;
}

uint8_t sd_acq_poll_due(uint8_t int_ok, uint32_t edges_since_poll, uint32_t since_poll_us, uint16_t period_us,
                        uint8_t batch) {
  if (!int_ok) return since_poll_us >= period_us;
  return edges_since_poll >= batch || since_poll_us >= (uint32_t)batch * period_us;
}

uint8_t sd_acq_int_dead(uint32_t produced, uint16_t fifo_bytes) {
  return produced == 0 && fifo_bytes >= 4 * SD_ACQ_PACKET_BYTES;
}

sd_acq_action_t sd_acq_on_fifo_poll(sd_acq_t *a, uint16_t fifo_bytes, uint32_t produced_before,
                                    uint32_t produced_after, uint8_t produced_valid) {
  if (produced_valid && !a->synced && produced_before != produced_after) return SD_ACQ_NONE;
  return sd_acq_on_fifo_count(a, fifo_bytes, 0, produced_after, produced_valid);
}

void sd_acq_stamp(const sd_acq_t *a, sd_acq_stamp_t *s, uint8_t int_ok, uint32_t produced, uint32_t edge_us,
                  uint32_t now_us) {
  s->newest_index = int_ok ? produced - 1u : a->next_index + a->pending - 1u;
  s->newest_us = int_ok ? edge_us : now_us;
}

uint32_t sd_acq_sample_us(const sd_acq_stamp_t *s, uint32_t index, uint16_t period_us) {
  return s->newest_us - (uint32_t)(s->newest_index - index) * period_us;
}

void sd_acq_divider_init(sd_acq_divider_t *d, uint16_t slow_hz, uint16_t sample_hz) {
  d->slow_hz = slow_hz;
  d->sample_hz = sample_hz ? sample_hz : 1;
  d->acc = 0;
}

uint8_t sd_acq_divider_tick(sd_acq_divider_t *d) {
  if (d->slow_hz >= d->sample_hz) return 1;  // slow part at least as fast: every sample
  d->acc = (uint16_t)(d->acc + d->slow_hz);
  if (d->acc >= d->sample_hz) {
    d->acc = (uint16_t)(d->acc - d->sample_hz);
    return 1;
  }
  return 0;
}

// Not inlined: the firmware sets up three sensors' health (~30 B of flash each inline).
__attribute__((noinline)) void sd_acq_health_init(sd_acq_health_t *h, uint8_t present, uint32_t now_us) {
  h->present = present;
  h->fails = 0;
  h->errors = 0;
  h->backoff = SD_ACQ_RETRY_BACKOFF_MAX;
  h->retry_us = now_us + SD_ACQ_RETRY_US;
}

uint8_t sd_acq_health_result(sd_acq_health_t *h, uint8_t ok, uint32_t now_us) {
  if (ok) {
    h->fails = 0;
    return 0;
  }
  if (h->errors != 0xFFFFu) h->errors++;
  if (!h->present) return 0;
  if (++h->fails >= SD_ACQ_HEALTH_FAILS_TO_DROP) {
    h->present = 0;
    h->fails = 0;
    h->backoff = 0;
    h->retry_us = now_us + SD_ACQ_RETRY_FIRST_US;
    return 1;
  }
  return 0;
}

uint8_t sd_acq_health_retry_due(sd_acq_health_t *h, uint32_t now_us) {
  if (h->present || !sd_acq_due(now_us, h->retry_us)) return 0;
  // 20 << 1..4 = 40..320 ms, then 500 ms (SD_ACQ_RETRY_BACKOFF_MAX: 20 << 5 > 500)
  uint32_t interval_us = SD_ACQ_RETRY_US;
  if (h->backoff < SD_ACQ_RETRY_BACKOFF_MAX && ++h->backoff < SD_ACQ_RETRY_BACKOFF_MAX) {
    interval_us = SD_ACQ_RETRY_FIRST_US;
    for (uint8_t i = h->backoff; i; i--) interval_us += interval_us;
  }
  h->retry_us = now_us + interval_us;
  return 1;
}

void sd_acq_health_found(sd_acq_health_t *h) {
  h->present = 1;
  h->fails = 0;
}

// ---- BMP180 ----
// Conversion times, datasheet §3.3.1 table: temperature 4.5 ms; pressure oss 0..3:
// 4.5, 7.5, 13.5, 25.5 ms. 0.5 ms margin for the internal oscillator.
static const uint16_t kBaroConvP_us[4] SD_FLASH = {5000, 8000, 14000, 26000};
static const uint16_t kBaroConvT_us = 5000;

uint32_t sd_acq_baro_conv_us(uint8_t oss) { return sd_flash_u16(&kBaroConvP_us[oss & 3]); }

void sd_acq_baro_init(sd_acq_baro_t *b, uint8_t oss, uint32_t now_us) {
  b->state = SD_ACQ_BARO_START_T;
  b->oss = (uint8_t)(oss & 3);
  b->due_us = now_us;
}

sd_acq_baro_action_t sd_acq_baro_poll(sd_acq_baro_t *b, uint32_t now_us) {
  if (!sd_acq_due(now_us, b->due_us)) return SD_ACQ_BARO_NONE;
  return (sd_acq_baro_action_t)b->state;
}

void sd_acq_baro_done(sd_acq_baro_t *b, uint8_t ok, uint32_t now_us) {
  if (!ok) {  // start over after a bus error, retry soon
    b->state = SD_ACQ_BARO_START_T;
    b->due_us = now_us + kBaroConvT_us;
    return;
  }
  switch (b->state) {
    case SD_ACQ_BARO_START_T:
      b->state = SD_ACQ_BARO_READ_T;
      b->due_us = now_us + kBaroConvT_us;
      break;
    case SD_ACQ_BARO_READ_T:  // the glue started the pressure conversion right after
      b->state = SD_ACQ_BARO_READ_P;
      b->due_us = now_us + sd_flash_u16(&kBaroConvP_us[b->oss & 3]);
      break;
    default:  // READ_P; the glue started the next temperature conversion
      b->state = SD_ACQ_BARO_READ_T;
      b->due_us = now_us + kBaroConvT_us;
      break;
  }
}
