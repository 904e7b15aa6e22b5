//! Dynamixel Protocol 2.0 codec and bus, GELLO leader arms, and a servo-bus emulator.
