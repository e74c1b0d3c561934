"""The console scripts, one module per command (setup.py entry points)."""
