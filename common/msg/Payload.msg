# A sample's exact msgpack payload, as it was on its key: a recording's channel for exact replay.
string key
uint8[] payload
