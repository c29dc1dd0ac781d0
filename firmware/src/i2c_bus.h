// i2c_bus: every GY-87 transfer goes through here: a TWI master at 400 kHz (the CPU
// sleeps while bytes are on the bus) with a timeout on every wait and bus recovery when a
// slave holds SDA low (see i2c_bus.cpp for why this is not the Wire library). Call with
// interrupts enabled: each wait sleeps until an interrupt.
#ifndef SD_I2C_BUS_H
#define SD_I2C_BUS_H
#include <stdint.h>

namespace i2c {
void begin();
bool write_reg(uint8_t addr, uint8_t reg, uint8_t value);
// Writes n consecutive registers (auto-increment, e.g. MPU-6050 register map §2).
bool write_regs(uint8_t addr, uint8_t reg, const uint8_t *values, uint8_t n);
// Reads n consecutive registers starting at reg. read_partial: 1 when this read failed
// after data bytes had been clocked out (a FIFO read then took part of a packet).
bool read_regs(uint8_t addr, uint8_t reg, uint8_t *out, uint8_t n);
extern uint8_t read_partial;
bool probe(uint8_t addr);
// Clocks out up to 9 SCL pulses while SDA is held low, sends a STOP, re-inits TWI.
void recover();
struct stats_t {
  uint16_t errors;      // failed transfers (NACK, timeout)
  uint16_t recoveries;  // bus recoveries run
};
extern stats_t stats;
}
#endif
