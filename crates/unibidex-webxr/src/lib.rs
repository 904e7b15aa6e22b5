//! WebXR input: HTTPS/WebSocket server, embedded page, pairing, haptics channel.
