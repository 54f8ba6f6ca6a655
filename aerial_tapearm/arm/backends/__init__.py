"""Arm backends that need nothing beyond numpy (the mock); others live beside what they need."""
