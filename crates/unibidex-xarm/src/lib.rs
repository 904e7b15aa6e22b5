//! UFACTORY xArm driver (TCP command and report sockets) and a protocol-faithful controller emulator.
