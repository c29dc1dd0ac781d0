// sd_ring: SPSC ring of fixed-size items (see sd_ring.h for the interrupt-safety rules).
#include "sd_ring.h"
#include <string.h>

// Keeps the compiler from moving the slot copy across the index update (both compilers are GCC).
#define SD_RING_BARRIER() __asm__ __volatile__("" ::: "memory")

int sd_ring_init(sd_ring_t *r, void *storage, uint16_t item_size, uint8_t capacity) {
  if (!r) return -1;
  r->storage = 0;
  r->item_size = 0;
  r->mask = 0;
  r->head = 0;
  r->tail = 0;
  r->overflows = 0;
  bool pow2 = capacity != 0 && (capacity & (capacity - 1u)) == 0;
  if (!storage || item_size == 0 || !pow2 || capacity > SD_RING_MAX_CAPACITY) return -1;
  r->storage = (uint8_t *)storage;
  r->item_size = item_size;
  r->mask = (uint8_t)(capacity - 1u);
  return 0;
}

static void count_overflow(sd_ring_t *r) {
  if (r->overflows != 0xFFFFu) r->overflows = (uint16_t)(r->overflows + 1u);
}

uint8_t *sd_ring_slot_write(sd_ring_t *r) {
  if (!r->storage || sd_ring_count(r) > r->mask) {  // full (or unusable ring)
    count_overflow(r);
    return 0;
  }
  return r->storage + (size_t)(r->head & r->mask) * r->item_size;
}

void sd_ring_commit(sd_ring_t *r) {
  if (!r->storage || sd_ring_count(r) > r->mask) return;
  SD_RING_BARRIER();
  r->head = (uint8_t)(r->head + 1u);
}

bool sd_ring_push(sd_ring_t *r, const void *item) {
  uint8_t *slot = sd_ring_slot_write(r);
  if (!slot) return false;
  memcpy(slot, item, r->item_size);
  sd_ring_commit(r);
  return true;
}

const uint8_t *sd_ring_peek(const sd_ring_t *r) {
  if (!r->storage || sd_ring_empty(r)) return 0;
  return r->storage + (size_t)(r->tail & r->mask) * r->item_size;
}

void sd_ring_drop(sd_ring_t *r) {
  if (!r->storage || sd_ring_empty(r)) return;
  SD_RING_BARRIER();
  r->tail = (uint8_t)(r->tail + 1u);
}

bool sd_ring_pop(sd_ring_t *r, void *item) {
  const uint8_t *slot = sd_ring_peek(r);
  if (!slot) return false;
  memcpy(item, slot, r->item_size);
  sd_ring_drop(r);
  return true;
}
