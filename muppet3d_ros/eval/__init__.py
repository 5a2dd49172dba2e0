"""Offline evaluation: pose accuracy, tracking metrics, 3D-POP reading and reports."""
