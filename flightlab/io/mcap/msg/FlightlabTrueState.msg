uint64 timestamp
float32[3] position
float32[3] velocity
float32[4] q
float32[3] rates
