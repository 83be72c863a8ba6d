// Declarations only: tools/sdk/include/user_interface.h of core 3.1.2 (NONOS
// SDK), the functions the glue calls, as that header declares them.
#pragma once
#include "Arduino.h"

#define STATION_IF 0x00
#define SOFTAP_IF 0x01

bool wifi_get_macaddr(uint8 if_index, uint8* macaddr);
bool wifi_set_macaddr(uint8 if_index, uint8* macaddr);
bool wifi_set_channel(uint8 channel);
