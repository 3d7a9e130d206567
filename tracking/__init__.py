"""Colour-label tracking: 640x480 video to 2D joint tracks. Qt-free."""
