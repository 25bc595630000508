"""Air-Ball flight-test harness: process control, the dialect, and ground-station helpers."""
