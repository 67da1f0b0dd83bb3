"""Tests of the VM tier (real SocketCAN, vcan0); they skip where vcan0 does not exist."""
