"""PlatformIO pre-script of the *_ota envs: one source of truth for the OTA password.

The password lives only in the environment variable RSSI_OTA_PASSWORD. This
script puts its MD5 into the image (ArduinoOTA.setPasswordHash: the image never
holds the password itself), and platformio.ini passes the same variable to
espota as --auth=... for the upload. Without it the build stops here with one
clear line, instead of flashing an image whose OTA password nobody knows or
failing later in espota with "Authentication Failed".
"""

import hashlib
import os
import sys

Import("env")  # noqa: F821  (SCons provides Import in PlatformIO scripts)

password = os.environ.get("RSSI_OTA_PASSWORD", "")
if not password:
    sys.stderr.write(
        "error: RSSI_OTA_PASSWORD is not set. Export the node's OTA password, e.g.\n"
        "  RSSI_OTA_PASSWORD='...' pio run -t upload -e target_node_ota\n"
        "The same value is hashed into the image (first flash over USB) and sent by\n"
        "espota on every upload over WiFi.\n")
    env.Exit(1)  # noqa: F821
if len(password) < 8:
    sys.stderr.write("error: RSSI_OTA_PASSWORD is shorter than 8 characters\n")
    env.Exit(1)  # noqa: F821

digest = hashlib.md5(password.encode("utf-8")).hexdigest()
env.Append(CPPDEFINES=[("OTA_PASSWORD_MD5", f'\\"{digest}\\"')])  # noqa: F821
