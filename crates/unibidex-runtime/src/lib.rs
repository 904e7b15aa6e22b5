//! The control loop of unibidex: ticks, scripted operator, replay input, statistics.
