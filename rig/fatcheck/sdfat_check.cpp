// SdFat check firmware for the virtual rig (built by rig/rig.mk only when SdFat is in
// .pio/libdeps/uno/SdFat): creates HELLO.TXT on the card's FAT32 volume, reads it back
// and prints the result; tests/rig/test_rig_sd.py then reads the image with mtools.
#include <Arduino.h>
#include <SPI.h>
#include <SdFat.h>

static SdFat sd;

static void halt() {
  Serial.flush();
  cli();
  for (;;) {}
}

void setup() {
  Serial.begin(115200);
  Serial.println(F("SDFAT_START"));
  if (!sd.begin(SdSpiConfig(10, DEDICATED_SPI, SD_SCK_MHZ(8)))) {
    Serial.print(F("SDFAT_BEGIN_FAIL "));
    Serial.println(sd.card()->errorCode(), HEX);
    halt();
  }
  Serial.print(F("SDFAT_FAT_TYPE "));
  Serial.println(sd.fatType());
  File f;
  if (!f.open("HELLO.TXT", O_WRONLY | O_CREAT | O_TRUNC)) {
    Serial.println(F("SDFAT_OPEN_FAIL"));
    halt();
  }
  for (int i = 0; i < 40; i++) {
    f.print(F("strapdown line "));
    f.println(i);
  }
  f.close();
  if (!f.open("HELLO.TXT", O_RDONLY)) {
    Serial.println(F("SDFAT_REOPEN_FAIL"));
    halt();
  }
  Serial.print(F("SDFAT_SIZE "));
  Serial.println((unsigned long)f.fileSize());
  char line[32];
  int n = f.fgets(line, sizeof line);
  Serial.print(F("SDFAT_FIRST "));
  Serial.print(n);
  Serial.print(' ');
  Serial.print(line);
  f.close();
  Serial.println(F("SDFAT_DONE"));
  halt();
}

void loop() {}
