// storage_sdfat: see storage_sdfat.h. SdFat 2.x (greiman/SdFat) is used for SdSpiCard only:
// SdSpiConfig(cs, SHARED_SPI, SD_SCK_MHZ(8), &spi driver), begin, readSector, writeStart,
// writeData, writeStop, isBusy, syncDevice. The file system is the
// core's sd_fat32.
#include "storage.h"
#if SD_BACKEND_SDFAT
#include <SdFat.h>
#include <avr/pgmspace.h>
#include <avr/wdt.h>
#include <new>
#include "clock.h"
#include "sd_fat32.h"
#include "storage_sdfat.h"
#include "uart.h"

// SdSpiCard's timeouts (init, write busy) use Arduino's millis(). The firmware has no
// timer0 tick (clock.h), so the core's millis() would stay 0 and a card stuck busy would
// hang until the watchdog. This one (1.024 ms units, wraps consistently with SdSpiCard's
// 16-bit differences) also keeps wiring.c and its timer0 interrupt out of the image.
extern "C" unsigned long millis(void) { return clock::micros() >> 10; }

#if SPI_DRIVER_SELECT != 3 || SD_CHIP_SELECT_MODE != 2
#error "build SdFat with -DSPI_DRIVER_SELECT=3 -DSD_CHIP_SELECT_MODE=2 (firmware.mk, platformio.ini)"
#endif

// SdFat's external-driver hooks (SdFatConfig.h: SPI_DRIVER_SELECT 3, SD_CHIP_SELECT_MODE 2):
// the ATmega328P SPI master by register (datasheet §19.5) and the CS pin by port bit, so
// neither Arduino's SPI library nor pinMode/digitalWrite (~450 B of flash) is linked.
// CS pins allowed by sd_params_cs_pin_ok: D8..D10 = PB0..PB2, A0..A3 (14..17) = PC0..PC3.
static volatile uint8_t *cs_port(SdCsPin_t pin) { return pin >= 14 ? &PORTC : &PORTB; }
static uint8_t cs_mask(SdCsPin_t pin) { return (uint8_t)(1u << (pin >= 14 ? pin - 14 : pin - 8)); }
void sdCsInit(SdCsPin_t pin) {
  volatile uint8_t *port = cs_port(pin);
  *port |= cs_mask(pin);        // high (deselected) before it becomes an output
  *(port - 1) |= cs_mask(pin);  // DDRx sits just below PORTx (datasheet §14.4)
}
void sdCsWrite(SdCsPin_t pin, bool level) {
  volatile uint8_t *port = cs_port(pin);
  if (level)
    *port |= cs_mask(pin);
  else
    *port &= (uint8_t)~cs_mask(pin);
}

namespace {
class SpiMaster : public SdSpiBaseClass {
 public:
  void begin(SdSpiConfig) override {
    // SS (PB2 = D10) must be an output for master mode even when CS is another pin;
    // SCK PB5 and MOSI PB3 outputs, MISO PB4 input (datasheet §19.3.2)
    PORTB |= (uint8_t)(1u << 2);
    DDRB |= (uint8_t)((1u << 2) | (1u << 3) | (1u << 5));
    DDRB &= (uint8_t) ~(1u << 4);
  }
  void activate() override {
    SPCR = spcr_;
    SPSR = spsr_;
  }
  // The SPI stays enabled (as Arduino's SPI.endTransaction leaves it): after a failed
  // writeData SdSpiCard has stopped SPI but still thinks a write is open, and its next
  // command first waits for the card (writeStop -> waitReady) without reactivating. With
  // SPE cleared SPIF never sets and xfer() would spin until the watchdog.
  void deactivate() override {}
  uint8_t receive() override { return xfer(0xFF); }
  // Block transfers keep the shift register busy: the next byte is fetched while the
  // current one shifts (16 cycles at 8 MHz), so a 512-byte block costs ~18 cycles a byte
  // instead of ~45 for a call per byte. SPIF is cleared by the SPSR read that saw it set
  // followed by the SPDR access (datasheet §19.5.2).
  uint8_t receive(uint8_t *buf, size_t n) override {
    if (n == 0) return 0;
    SPDR = 0xFF;
    for (size_t i = 1; i < n; i++) {
      wait_spif();
      const uint8_t b = SPDR;
      SPDR = 0xFF;
      buf[i - 1] = b;
    }
    wait_spif();
    buf[n - 1] = SPDR;
    return 0;
  }
  void send(uint8_t b) override { xfer(b); }
  void send(const uint8_t *buf, size_t n) override {
    if (n == 0) return;
    SPDR = buf[0];
    for (size_t i = 1; i < n; i++) {
      const uint8_t b = buf[i];
      wait_spif();
      SPDR = b;
    }
    wait_spif();
    (void)SPDR;
  }
  // SdSpiCard asks for <= 400 kHz while the card initialises, then for SD_SCK_MHZ(8):
  // F_CPU / 64 = 250 kHz (SPR1) or F_CPU / 2 = 8 MHz (SPI2X), datasheet Table 19-5
  void setSckSpeed(uint32_t max_hz) override {
    const bool fast = max_hz >= F_CPU / 2;
    spcr_ = (uint8_t)((1u << SPE) | (1u << MSTR) | (fast ? 0u : (1u << SPR1)));  // mode 0
    spsr_ = fast ? (uint8_t)(1u << SPI2X) : 0;
  }

 private:
  static inline void wait_spif() {
    while (!(SPSR & (1u << SPIF))) {}
  }
  static uint8_t xfer(uint8_t b) {
    SPDR = b;
    while (!(SPSR & (1u << SPIF))) {}
    return SPDR;
  }
  uint8_t spcr_ = (uint8_t)((1u << SPE) | (1u << MSTR) | (1u << SPR1));  // 250 kHz until set
  uint8_t spsr_ = 0;
};
SpiMaster g_spi;
}  // namespace

namespace sdcard {
// The card object is constructed by begin() (placement new; nothing touches it before),
// not by a static constructor: the image then has no global constructor at all
// (__do_global_ctors, its table jump and the constructor call: 42 B of flash).
union CardSlot {
  constexpr CardSlot() : none() {}
  uint8_t none;
  SdSpiCard card;
};
static CardSlot g_slot;
static SdSpiCard &g_card = g_slot.card;
static sd_fat32_t g_vol;
// &g_vol hidden from the optimiser for the sd_fat32 calls: otherwise link-time constant
// propagation specialises the whole allocator on the one volume and every field access
// becomes a 4-byte absolute lds/sts instead of a 2-byte pointer-relative ldd/std
// (272 B of flash with avr-gcc 5.4).
static sd_fat32_t *vol() {
  sd_fat32_t *p = &g_vol;
  __asm__("" : "+r"(p));
  return p;
}
static uint32_t g_written;  // blocks written into the file
static uint8_t g_status = storage::ST_SD_ABSENT;
static int8_t g_fs_error;

// 256 MiB per run (~5.8 h at 250 Hz: one 512-byte block per 40 ms); halved until the card
// has that much contiguous free space, at least 1 MiB (~80 s).
static const uint32_t kPreallocSectors = (256UL << 20) / 512;
static const uint32_t kPreallocMinSectors = (1UL << 20) / 512;

// Sector callbacks of sd_fat32. The free-space scan of a big, full card reads thousands
// of FAT sectors (~1 ms each): the watchdog (1 s) is petted per sector.
static bool card_read(void *, uint32_t lba, uint8_t *buf) {
  wdt_reset();
  return g_card.readSector(lba, buf);
}
static bool card_write(void *, uint32_t lba, const uint8_t *buf) {
  wdt_reset();
  // a one-block streaming write (CMD25 + stop token; SD spec §7.2.4) instead of
  // writeSector (CMD24): the logging path links it anyway, writeSector would be ~130 B more
  return g_card.writeStart(lba) && g_card.writeData(buf) && g_card.writeStop();
}

// The card is alone on the SPI bus. With -DENABLE_DEDICATED_SPI=0 (for SdFat and this file)
// SdSpiCard leaves out its multi-sector read/write paths; the streaming write is the same.
#if ENABLE_DEDICATED_SPI
static const uint8_t kSpiMode = DEDICATED_SPI;
#else
static const uint8_t kSpiMode = SHARED_SPI;
#endif

// Without a card SdSpiCard::begin retries CMD0 for SD_INIT_TIMEOUT (2 s, SdCardInfo.h),
// longer than the 1 s watchdog that is running when `start` re-initialises the card.
// begin is bounded by SdSpiCard's own millis() timeouts, so the watchdog is off meanwhile
// (a 4 s watchdog period instead did not hold on the virtual rig's simavr watchdog).
// Then the volume is mounted and judged (sd_fat32_mount, sd_fat32_suits): card() says
// what the card holds before any run.
static uint8_t g_kind = storage::CARD_NONE;

// a volume or file error (sd_fat32_status_t): its card kind (storage::CARD_*) and status bits
static void fail(int8_t e) {
  static_assert(SD_FAT32_E_FAT16 == -12 && SD_FAT32_E_EXFAT == -13 && SD_FAT32_E_SMALL_CLUSTERS == -14 &&
                    storage::CARD_FAT16 == 3 && storage::CARD_EXFAT == 4 && storage::CARD_SMALL_CLUSTERS == 5,
                "kind = -9 - e for FAT16, exFAT, small clusters");
  static_assert(SD_FAT32_E_NAMES == -7 && SD_FAT32_E_DIR_FULL == -8 && SD_FAT32_E_NO_SPACE == -9,
                "full: -7..-9");
  g_fs_error = e;
  uint8_t k = storage::CARD_ERROR;
  g_status = storage::ST_SD_ERROR;
  if (e <= SD_FAT32_E_FAT16)
    k = (uint8_t)(-9 - e);
  else if (e <= SD_FAT32_E_NAMES && e >= SD_FAT32_E_NO_SPACE) {
    k = storage::CARD_FULL;
    g_status = storage::ST_SD_FULL;
  }
  g_kind = k;
}

void begin(uint8_t cs_pin, uint8_t *buf) {
  wdt_disable();
  new (&g_slot.card) SdSpiCard();
  const bool ok = g_card.begin(SdSpiConfig(cs_pin, kSpiMode, SD_SCK_MHZ(8), &g_spi));
  wdt_enable(WDTO_1S);
  g_status = storage::ST_SD_ABSENT;
  g_kind = storage::CARD_NONE;
  if (!ok) return;
  int8_t e = sd_fat32_mount(vol(), card_read, card_write, 0, buf);
  if (!e) e = sd_fat32_suits(vol());
  g_status = 0;
  g_kind = 0;
  if (e) fail(e);
}

// "# card: <what>; <what to do>" (docs/firmware.md "Card")
static const char k_card_text[] PROGMEM =
    "ok\0none, insert one\0full, delete logs\0FAT16\0exFAT\0clusters < 8K\0error ";
void report() {
  uart::print_P(PSTR("# card: "));
  const char *p = k_card_text;
  for (uint8_t k = g_kind; k; k--)
    while (pgm_read_byte(p++)) {}
  uart::print_P(p);
  if (g_kind == storage::CARD_ERROR) uart::print_hex8((uint8_t)-g_fs_error);
  if (g_kind >= storage::CARD_FAT16) uart::print_P(PSTR(", format FAT32 32K clusters"));
  uart::println();
}

bool open_next(uint32_t *run_number, uint8_t *buf) {
  if (!g_kind) {  // a card whose volume suits (begin)
    g_written = 0;
    int8_t e = sd_fat32_create(vol(), buf, kPreallocSectors, kPreallocMinSectors);
    if (e == SD_FAT32_OK) {
      if (g_card.writeStart(g_vol.first_lba)) {
        g_status = storage::ST_SD_LOGGING;
        g_fs_error = 0;
        *run_number = g_vol.file_number;
        return true;
      }
      sd_fat32_close(vol(), buf, 0);  // keep an empty file, free the preallocation
      g_card.syncDevice();
      e = SD_FAT32_E_WRITE;
    }
    fail(e);
  }
  report();
  return false;
}

bool logging() { return (g_status & storage::ST_SD_LOGGING) != 0; }

bool busy() { return g_card.isBusy(); }

void write(const uint8_t *block) {
  if (!logging()) return;
  if (!g_card.writeData(block)) {
    fail(SD_FAT32_E_WRITE);  // logging flag cleared with the rest
    return;
  }
  if (++g_written == g_vol.sectors) {  // preallocated space used up: card full for us
    g_card.writeStop();
    fail(SD_FAT32_E_NO_SPACE);
  }
}

void close(uint8_t *buf) {
  if (logging()) g_card.writeStop();
  if (g_vol.state == 2) {  // a file is open: FAT work only now
    int8_t e = sd_fat32_close(vol(), buf, g_written * 512UL);
    if (!g_card.syncDevice() && !e) e = SD_FAT32_E_WRITE;  // last sector programmed
    if (e) fail(e);
  }
  g_status = (uint8_t)(g_status & ~storage::ST_SD_LOGGING);
}

uint8_t status() { return g_status; }
uint8_t card() { return g_kind; }
int8_t fs_error() { return g_fs_error; }
uint32_t blocks_written() { return g_written; }
}  // namespace sdcard
#endif
