uint64 timestamp
bool landed
bool maybe_landed
bool ground_contact
