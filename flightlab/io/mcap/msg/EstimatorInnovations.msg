uint64 timestamp
float32[2] gps_hvel
float32 gps_vvel
float32[2] gps_hpos
float32 baro_vpos
