// mag: magnetometer behind the MPU-6050 I2C bypass. HMC5883L at 0x1E (datasheet Honeywell
// HMC5883L rev E) or, detected automatically, the QMC5883L clone at 0x0D (QST datasheet
// rev C). Output in body axes x, y, z and sensor LSB.
// Deviation: the HMC5883L runs single measurements at 75 Hz instead of continuous mode
// (why: mag.cpp read()).
#ifndef SD_MAG_H
#define SD_MAG_H
#include <stdint.h>

namespace mag {
// Detects which part answers, configures it and reads the configuration back. gain: HMC
// CRB GN 0..7; QMC 0: 2 G, 1: 8 G. Returns sd_mag_kind_t (SD_MAG_NONE when nothing answers
// or the chip does not hold what was written); id gets the identification bytes.
uint8_t detect_and_configure(uint8_t gain, uint8_t id[3]);
// Poll rate: HMC5883L single measurements triggered at 75 Hz (the paper's and the
// datasheet's default output rate); QMC5883L continuous at 100 Hz, its DRDY bit polled at
// twice that so no conversion is missed.
uint16_t poll_hz(uint8_t kind);
// Minimum time between two reads (HMC: conversion time after a trigger).
uint32_t min_spacing_us(uint8_t kind);
enum result_t { READ_FAIL = 0, READ_OK = 1, READ_NOT_READY = 2 };
// Reads one sample (body axes). overflow: the QMC's OVL bit; the HMC's overflow code (-4096
// on a chip axis, datasheet Table 16) is in the values, flagged by sd_log_sample_flags.
result_t read(uint8_t kind, int16_t out[3], uint8_t *overflow);
}
#endif
