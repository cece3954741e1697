uint64 timestamp
uint8 arming_state
uint8 nav_state
uint8 vehicle_type
bool is_vtol
