// Compiled only by `make cross`: one buffer the size of each app object, so
// xtensa-lx106-elf-nm reports the RAM every role's logic takes on the chip.
#include "rssilink.h"

extern "C" {
char ram_of_coordinator_app[sizeof(rssilink::CoordinatorApp)];
char ram_of_node_app[sizeof(rssilink::NodeApp)];
char ram_of_gyro_heading[sizeof(rssilink::GyroHeading)];
}
