"""A 3Dconnexion SpaceMouse as a teleoperation device, with patchdata's keyboard commands.

The cap moves the hand relative to the view, like the arrow keys: push it away from you to
move the hand away on screen, sideways to move it sideways, lift or press it to raise or
lower the hand, twist it to turn the hand about the vertical. A full deflection moves one
step (``--teleop-step``) per control step; hold Ctrl on the keyboard for fine steps. Small
deflections (under :attr:`SpaceMouseDevice.DEAD_ZONE`) are no motion, so a hand at rest is a
hold and gets no DART noise. The left button closes or opens the gripper, the right button
marks the start of the skill; everything else is on the keyboard (Enter, Delete, Shift+R,
``+``, Shift+C: :mod:`patchdata.experts.teleop_keys`).

The device is read through hidapi (the ``hid`` module, imported only when a SpaceMouse is
chosen), with the vendor and product ids robosuite uses; HID reports are decoded by
:meth:`SpaceMouseDevice.feed`, which a test can call with recorded reports.

Usage::

    mouse = SpaceMouseDevice()          # opens the device and listens to the keyboard
    mouse.start()
    reading = mouse.read()
"""

from __future__ import annotations

import threading

import numpy as np

from patchdata.experts.teleop_keys import KeyboardDevice, Reading

VENDOR_ID = 9583
"""3Dconnexion (robosuite's ``SPACEMOUSE_VENDOR_ID``)."""
PRODUCT_ID = 50734
"""SpaceMouse Wireless (robosuite's ``SPACEMOUSE_PRODUCT_ID``); others are found by vendor."""
FULL_SCALE = 350.0
"""Raw axis reading of a full deflection."""


def _int16(low: int, high: int) -> int:
    value = low | (high << 8)
    return value - 65536 if value >= 32768 else value


class SpaceMouseDevice:
    """The SpaceMouse plus the keyboard's commands (module docstring)."""

    name = "spacemouse"
    DEAD_ZONE = 0.1
    """Deflections below this fraction of full scale are no motion."""

    def __init__(self, keys: KeyboardDevice | None = None, open_device: bool = True) -> None:
        self.keys = keys or KeyboardDevice()
        self._lock = threading.Lock()
        self._axes = np.zeros(6)
        """right, away, up, roll, pitch, twist (counter-clockwise seen from above); [-1, 1]."""
        self._buttons = 0
        self._hid = None
        self._thread = None
        self._running = False
        if open_device:
            self._open()

    def _open(self) -> None:
        import hid

        device = hid.device()
        try:
            device.open(VENDOR_ID, PRODUCT_ID)
        except OSError:
            found = [d for d in hid.enumerate() if d.get("vendor_id") == VENDOR_ID]
            if not found:
                raise OSError("no 3Dconnexion SpaceMouse found; connect it (and check the udev permissions of /dev/hidraw*)") from None
            device.open_path(found[0]["path"])
        self._hid = device

    # -- reports --------------------------------------------------------------------------
    def feed(self, report: bytes | list[int]) -> None:
        """Decode one HID report: 1 = translation (and rotation, newer models), 2 = rotation, 3 = buttons."""
        r = list(report)
        if not r:
            return
        with self._lock:
            if r[0] == 1 and len(r) >= 7:
                x, y, z = (_int16(r[i], r[i + 1]) / FULL_SCALE for i in (1, 3, 5))
                self._axes[:3] = np.clip([x, -y, -z], -1.0, 1.0)
                if len(r) >= 13:
                    self._set_rotation(r[7:13])
            elif r[0] == 2 and len(r) >= 7:
                self._set_rotation(r[1:7])
            elif r[0] == 3 and len(r) >= 2:
                pressed = r[1] & ~self._buttons
                self._buttons = r[1]
                if pressed & 1:
                    self.keys.command("gripper")
                if pressed & 2:
                    self.keys.command("skill")

    def _set_rotation(self, b: list[int]) -> None:
        roll, pitch, yaw = (_int16(b[i], b[i + 1]) / FULL_SCALE for i in (0, 2, 4))
        self._axes[3:] = np.clip([roll, pitch, -yaw], -1.0, 1.0)

    # -- reading --------------------------------------------------------------------------
    def read(self, taps: bool = True) -> Reading:
        """The keyboard's reading with the cap's deflection added (dead zone applied); the
        cap is read every step, ``taps`` holds back only the keyboard's."""
        reading = self.keys.read(taps)
        with self._lock:
            axes = self._axes.copy()
        axes[np.abs(axes) < self.DEAD_ZONE] = 0.0
        reading.move = np.clip(reading.move + axes[:3], -1.0, 1.0)
        reading.turn = float(np.clip(reading.turn + axes[5], -1.0, 1.0))
        reading.fine = reading.fine or self.keys.held("ctrl")
        return reading

    def held(self, modifier: str) -> bool:
        """Whether a keyboard modifier is held now."""
        return self.keys.held(modifier)

    def clear(self) -> None:
        """Forget pending keyboard taps and commands."""
        self.keys.clear()

    @property
    def live(self) -> bool:
        """Whether anything can still give input."""
        return self._running or self.keys.live

    def start(self) -> None:
        """Read the device in a thread and listen to the keyboard."""
        self.keys.start()
        if self._hid is not None and self._thread is None:
            self._running = True
            self._thread = threading.Thread(target=self._loop, name="spacemouse", daemon=True)
            self._thread.start()

    def _loop(self) -> None:
        while self._running:
            report = self._hid.read(13, 50)
            if report:
                self.feed(report)

    def stop(self) -> None:
        """Stop reading."""
        self._running = False
        self.keys.stop()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
            self._thread = None
