"""MTP reconstruction: 2D joint tracks to 3D motion of a 17-joint skeleton. Qt-free."""
