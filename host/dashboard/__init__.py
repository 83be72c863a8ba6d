"""python -m host.dashboard: every site and target on one MQTT broker in one web page."""
