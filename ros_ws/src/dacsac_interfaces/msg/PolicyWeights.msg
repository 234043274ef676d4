# A full set of actor weights pushed from a trainer to policy nodes.
# payload holds the bytes of `format`; receivers validate shapes and version before using them.
std_msgs/Header header
uint64 version             # rises by one with every push from one trainer
string format              # e.g. "safetensors/v1"; never a pickle
uint8[] payload
