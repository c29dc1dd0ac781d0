// sd_ring: fixed-capacity FIFO of fixed-size items over caller-supplied storage.
// Never overwrites: a push into a full ring is refused and counted in `overflows`.
//
// Interrupt safety (single producer / single consumer, e.g. producer = ISR, consumer =
// loop, or the reverse): the producer only writes `head` and `overflows`, the consumer
// only writes `tail`. Both indices are free-running uint8_t, so on the AVR every index
// read/write is a single, atomic byte access and no interrupt lock is needed. The item
// is copied into the slot BEFORE `head` is advanced (compiler barrier), and read out of
// its slot BEFORE `tail` is advanced. Capacity is a power of two, 1..128.
// Zero-copy variants: sd_ring_slot_write()/sd_ring_commit() and sd_ring_peek()/sd_ring_drop().
#ifndef SD_RING_H
#define SD_RING_H
#include <stddef.h>
#include <stdint.h>

#define SD_RING_MAX_CAPACITY 128

struct sd_ring_t {
  uint8_t *storage;             // capacity * item_size bytes, caller-owned
  uint16_t item_size;           // bytes per item
  uint8_t mask;                 // capacity - 1
  volatile uint8_t head;        // items pushed (mod 256), written by the producer only
  volatile uint8_t tail;        // items popped (mod 256), written by the consumer only
  volatile uint16_t overflows;  // refused pushes (saturates at 65535), producer only
};

// Returns 0, or -1 if a pointer is null, item_size is 0 or capacity is not a power of two
// in 1..SD_RING_MAX_CAPACITY (the ring is then left unusable: every push is refused).
int sd_ring_init(sd_ring_t *r, void *storage, uint16_t item_size, uint8_t capacity);
static inline uint8_t sd_ring_capacity(const sd_ring_t *r) { return (uint8_t)(r->mask + 1u); }
static inline uint8_t sd_ring_count(const sd_ring_t *r) { return (uint8_t)(r->head - r->tail); }
static inline uint8_t sd_ring_free(const sd_ring_t *r) {
  return (uint8_t)(sd_ring_capacity(r) - sd_ring_count(r));
}
static inline bool sd_ring_empty(const sd_ring_t *r) { return r->head == r->tail; }

// Producer side.
bool sd_ring_push(sd_ring_t *r, const void *item);  // false (and overflows++) when full
uint8_t *sd_ring_slot_write(sd_ring_t *r);          // free slot to fill, or 0 (overflows++) when full
void sd_ring_commit(sd_ring_t *r);                  // publishes the slot from sd_ring_slot_write
// Consumer side.
bool sd_ring_pop(sd_ring_t *r, void *item);       // false when empty
const uint8_t *sd_ring_peek(const sd_ring_t *r);  // oldest item in place, or 0 when empty
void sd_ring_drop(sd_ring_t *r);                  // removes the oldest item (after peek)
#endif
