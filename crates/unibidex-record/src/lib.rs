//! Demonstration recording: LeRobot v3 datasets, MCAP raw logs, readers for replay.
