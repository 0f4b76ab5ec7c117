"""The coaching session (state machine), its runner, the systemd service and the demo."""
