"""A virtual SDL joystick in pygame's own SDL2 library (ctypes), for tests.

SDL_JoystickAttachVirtual creates a device that SDL (and so pygame) lists
like real hardware: no /dev/uinput, no gamepad needed.
"""

from __future__ import annotations

import ctypes
import glob
import os

from gcs.teleop.sources import init_sdl

SDL_JOYSTICK_TYPE_GAMECONTROLLER = 1


def _sdl() -> ctypes.CDLL:
    pg = init_sdl()
    base = os.path.dirname(pg.__file__)
    libs = glob.glob(os.path.join(base, "..", "pygame.libs", "libSDL2-2*")) or glob.glob(
        os.path.join(base, ".dylibs", "libSDL2*")
    )
    if not libs:
        raise RuntimeError("pygame's bundled SDL2 library not found")
    lib = ctypes.CDLL(libs[0])  # same path pygame loaded: the same library instance
    lib.SDL_JoystickAttachVirtual.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_int, ctypes.c_int]
    lib.SDL_JoystickAttachVirtual.restype = ctypes.c_int
    lib.SDL_JoystickDetachVirtual.argtypes = [ctypes.c_int]
    lib.SDL_JoystickOpen.argtypes = [ctypes.c_int]
    lib.SDL_JoystickOpen.restype = ctypes.c_void_p
    lib.SDL_JoystickClose.argtypes = [ctypes.c_void_p]
    lib.SDL_JoystickSetVirtualAxis.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_int16]
    lib.SDL_JoystickSetVirtualButton.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_uint8]
    lib.SDL_GetError.restype = ctypes.c_char_p
    return lib


class VirtualJoystick:
    def __init__(self, naxes: int = 6, nbuttons: int = 12) -> None:
        self.sdl = _sdl()
        self.index = self.sdl.SDL_JoystickAttachVirtual(SDL_JOYSTICK_TYPE_GAMECONTROLLER, naxes, nbuttons, 1)
        if self.index < 0:
            raise RuntimeError(f"SDL_JoystickAttachVirtual failed: {self.sdl.SDL_GetError().decode()}")
        self.handle = self.sdl.SDL_JoystickOpen(self.index)
        init_sdl().event.pump()

    def axis(self, i: int, value: float) -> None:
        """Set axis ``i`` to ``value`` in [-1, 1]."""
        v = int(max(-32768, min(32767, round(value * 32767))))
        self.sdl.SDL_JoystickSetVirtualAxis(self.handle, i, v)

    def button(self, i: int, down: bool) -> None:
        self.sdl.SDL_JoystickSetVirtualButton(self.handle, i, 1 if down else 0)

    def close(self) -> None:
        self.sdl.SDL_JoystickClose(self.handle)
        self.sdl.SDL_JoystickDetachVirtual(self.index)
        init_sdl().event.pump()
