// Declarations only: the ESP8266 SDK calls the glue uses.
#pragma once
#include <stdint.h>
#define STATION_IF 0x00
#define SOFTAP_IF 0x01
bool wifi_set_macaddr(uint8_t if_index, uint8_t* macaddr);
bool wifi_set_channel(uint8_t channel);
