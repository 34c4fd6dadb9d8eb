"""The pieces of `mgl-gi view` (mgl_gi/viewer.py holds the Viewer and its command line):

    views.py       what can be shown: a pool buffer and how the blit maps it to colours
    blit.py        draws a buffer into the window (glsl/blit.glsl)
    fly_camera.py  the fly camera (pure Python) and camera keys as TOML
    keys.py        the key table: what each key does, and the help made from it
    display.py     opening the glfw window, and saying in one line why it cannot be opened
"""
