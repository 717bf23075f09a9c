"""Serial port for the hand computer: pyserial by port name or URL.

What the device drivers need from a UART and nothing more:

* open by endpoint (``serial:/dev/ttyUSB0``, a simulator's
  ``serial:/dev/pts/N?baud=1000000``, a bare path, or any pyserial URL such as
  ``loop://`` or ``socket://host:port``; :mod:`protocols.endpoint`), with a
  clear :class:`PortNotFoundError` when it is missing or busy;
* reads that block in the kernel (``select``) until bytes arrive or an
  absolute deadline passes: no busy waiting, the CPU idles while a reply is
  awaited; :meth:`SerialPort.read_into` sleeps until a given number of bytes
  is there (termios ``VMIN``, which ``select`` honours on a tty in raw mode),
  so a reply costs one wake-up instead of one per chunk, and reads into a
  reused buffer (no allocation per read);
* optional half-duplex echo removal: on a bus whose adapter hears its own
  transmitter the bytes we write come back first; they are read back and
  compared, so an echo is never mistaken for a reply (Protocol 1.0's echo looks
  like a valid status packet);
* optional direction control for RS-485 adapters without automatic direction:
  either the kernel's RS-485 mode or toggling RTS around each write. Both fail
  on a pty (ENOTTY); the error says so instead of breaking later calls.
"""

from __future__ import annotations

import errno
import os
import select
import termios
import time
from typing import Any, Literal

import serial
import serial.rs485

from handctl.errors import EchoError, PortNotFoundError, TransportError
from handctl.transports import tap as _tap
from protocols.endpoint import Endpoint, EndpointError

Direction = Literal["none", "rts", "rs485"]
#: How :meth:`SerialPort.read_into` waits (docs/dynamixel.md "How the host waits"):
#: ``"kernel"`` sleeps in select until the wanted bytes are there (VMIN), the default;
#: ``"chunks"`` wakes for every chunk that arrives; ``"spin"`` polls without sleeping
#: (what ROBOTIS's SDK does; for comparison only).
WaitMode = Literal["kernel", "chunks", "spin"]

#: termios VMIN is one byte: larger waits are made in steps of this many bytes.
MAX_VMIN = 255
RX_BUFFER_BYTES = 4096


class SerialPort:
    """A UART opened through pyserial, with deadline-based reads."""

    def __init__(
        self,
        port: str,
        baud: int | None = None,
        *,
        echo: bool = False,
        direction: Direction = "none",
        exclusive: bool = True,
        bits_per_char: int = 10,
    ) -> None:
        try:
            endpoint = Endpoint.parse(port)
        except EndpointError as exc:
            raise PortNotFoundError(port, exc.why) from None
        if endpoint.scheme != "serial":
            raise PortNotFoundError(port, f"not a serial endpoint ({endpoint.scheme}:); "
                                          "expected serial:/dev/ttyUSB0 or a device path")
        try:
            baud = endpoint.setting("baud", baud, 57600 if baud is None else baud)
        except EndpointError as exc:
            raise PortNotFoundError(port, exc.why) from None
        #: what the user named (shown in messages); ``path`` is what is opened
        self.port_name = port
        self.path = endpoint.address
        port = endpoint.address
        self.echo = echo
        self.direction = direction
        self.bits_per_char = bits_per_char
        #: how :meth:`read_into` waits (see :data:`WaitMode`)
        self.wait: WaitMode = "kernel"
        #: a reusable receive buffer for :meth:`read_into` (and a view of it)
        self.rx_buffer = bytearray(RX_BUFFER_BYTES)
        self.rx_view = memoryview(self.rx_buffer)
        self._vmin: int | None = None  # VMIN last set (None: unknown, pyserial may reset it)
        self._byte_time_s: float | None = None
        self._attrs: list[Any] | None = None  # termios attributes, kept for VMIN changes
        try:
            if "://" in port:
                self._serial = serial.serial_for_url(port, baudrate=baud, timeout=0,
                                                     do_not_open=True)
            else:
                self._serial = serial.Serial(baudrate=baud, timeout=0, exclusive=exclusive)
                self._serial.port = port
            self._serial.open()
        except (serial.SerialException, OSError, ValueError) as exc:
            raise PortNotFoundError(port, _why(exc)) from exc
        # Fast path for real (POSIX) ports: select + os.read on the descriptor.
        # pyserial re-applies termios on every timeout change (tcsetattr), which
        # costs more than the whole Dynamixel transaction at 1 Mbps.
        self._fd: int | None = None
        if isinstance(self._serial, serial.Serial) and "://" not in port:
            try:
                self._fd = self._serial.fileno()
            except (AttributeError, OSError, serial.SerialException):
                self._fd = None
        if direction == "rs485":
            try:
                self._serial.rs485_mode = serial.rs485.RS485Settings()
            except (ValueError, OSError, serial.SerialException) as exc:
                self._serial.close()
                raise TransportError(
                    f"{port}: kernel RS-485 mode is not supported by this port ({exc}); "
                    "use direction='rts' or an adapter with automatic direction control"
                ) from exc
        elif direction == "rts":
            try:
                self._serial.rts = False
            except (OSError, serial.SerialException) as exc:
                self._serial.close()
                raise TransportError(
                    f"{port}: cannot drive RTS for direction control ({exc}); a "
                    "pseudo-terminal has no modem lines"
                ) from exc

    # -- properties -----------------------------------------------------------
    @property
    def baud(self) -> int:
        """Current baud rate, bit/s."""
        return int(self._serial.baudrate)

    @baud.setter
    def baud(self, value: int) -> None:
        try:
            self._serial.baudrate = value
        except (ValueError, serial.SerialException) as exc:
            raise TransportError(f"{self.port_name}: cannot set baud {value}: {exc}") from exc
        self._vmin = None  # pyserial rewrote termios
        self._byte_time_s = None

    @property
    def byte_time_s(self) -> float:
        """Duration of one character at the current baud, s."""
        if self._byte_time_s is None:
            self._byte_time_s = self.bits_per_char / self.baud
        return self._byte_time_s

    @property
    def is_open(self) -> bool:
        """True until :meth:`close`."""
        return bool(self._serial.is_open)

    # -- I/O ------------------------------------------------------------------
    def write(self, data: bytes | bytearray | memoryview) -> None:
        """Send ``data``; with echo on, read the echo back and verify it."""
        if self.direction == "rts":
            self._serial.rts = True
        try:
            written = 0
            if self._fd is not None:
                try:
                    written = os.write(self._fd, data)
                except BlockingIOError:
                    written = 0
            if written < len(data):
                self._serial.write(data[written:])
            if self.direction == "rts":
                self._serial.flush()  # drain before releasing the line
        except (serial.SerialException, OSError) as exc:
            raise TransportError(f"{self.port_name}: write failed: {_why(exc)}") from exc
        finally:
            if self.direction == "rts":
                self._serial.rts = False
        if _tap.sink is not None:
            _tap.sink.record(self.port_name, "tx", data)
        if self.echo:
            deadline = time.monotonic() + len(data) * self.byte_time_s + 0.05
            got = self.read_exact(len(data), deadline)
            if got != data:
                raise EchoError(
                    f"{self.port_name}: half-duplex echo mismatch: sent {data.hex(' ')}, "
                    f"heard {got.hex(' ') or 'nothing'} (a collision, or echo set but "
                    "the adapter does not echo)"
                )

    def read_some(self, deadline: float, max_bytes: int = 4096) -> bytes:
        """Return the bytes available, waiting until at least one or ``deadline``.

        ``deadline`` is a ``time.monotonic()`` instant; returns ``b""`` on timeout.
        """
        if self._fd is not None:
            data = self._read_fd(deadline, max_bytes)
        else:
            data = self._read_serial(deadline, max_bytes)
        if data and _tap.sink is not None:
            _tap.sink.record(self.port_name, "rx", data)
        return data

    def _read_serial(self, deadline: float, max_bytes: int) -> bytes:
        remaining = deadline - time.monotonic()
        try:
            waiting = self._serial.in_waiting
            if waiting:
                return bytes(self._serial.read(min(waiting, max_bytes)))
            if remaining <= 0:
                return b""
            self._serial.timeout = remaining
            first = self._serial.read(1)
            if not first:
                return b""
            more = self._serial.in_waiting
            if more:
                self._serial.timeout = 0
                return bytes(first) + bytes(self._serial.read(min(more, max_bytes - 1)))
            return bytes(first)
        except (serial.SerialException, OSError) as exc:
            raise TransportError(f"{self.port_name}: read failed: {_why(exc)}") from exc

    def _read_fd(self, deadline: float, max_bytes: int) -> bytes:
        fd = self._fd
        assert fd is not None
        self._set_vmin(1)
        while True:
            remaining = deadline - time.monotonic()
            try:
                ready, _, _ = select.select([fd], [], [], max(remaining, 0.0))
            except InterruptedError:
                continue
            if not ready:
                return b""
            try:
                data = os.read(fd, max_bytes)
            except BlockingIOError:
                continue
            except OSError as exc:
                if exc.errno == errno.EAGAIN:
                    continue
                raise TransportError(f"{self.port_name}: read failed: {_why(exc)}") from exc
            if not data:
                # readable but empty: the device went away (USB unplugged, pty closed)
                raise TransportError(f"{self.port_name}: device disconnected")
            return data

    def read_into(self, buf: memoryview, want: int, until: float) -> int:
        """Wait until ``want`` bytes are there or ``until`` passes; read what is there.

        Reads at most ``len(buf)`` bytes into ``buf`` and returns how many (0 if
        nothing came by ``until``, a ``time.monotonic()`` instant). With
        :attr:`wait` ``"kernel"`` the thread sleeps until the kernel holds
        ``want`` bytes (up to 255 at a time), so a whole reply costs one wake-up.
        """
        fd = self._fd
        if fd is None:
            return self._read_into_pyserial(buf, want, until)
        mode = self.wait
        self._set_vmin(min(max(want, 1), MAX_VMIN) if mode == "kernel" else 1)
        while True:
            if mode == "spin":
                n = self._readv(fd, buf)
                if n or time.monotonic() >= until:
                    return n
                continue
            remaining = until - time.monotonic()
            try:
                ready, _, _ = select.select([fd], [], [], remaining if remaining > 0 else 0.0)
            except InterruptedError:
                continue
            n = self._readv(fd, buf)
            if n and n < want:
                # Linux hands a tty's input over at most 64 bytes per read(2) while
                # VMIN is above 64 (n_tty through a 64-byte kernel buffer): take the
                # rest that select already counted, without another wake-up.
                size = len(buf)
                while n < want and n < size:
                    more = self._readv(fd, buf[n:])
                    if not more:
                        break
                    n += more
            if n or not ready:
                # Timed out: whatever did arrive (fewer than wanted) is read all the same.
                return n

    def _readv(self, fd: int, buf: memoryview) -> int:
        try:
            n = os.readv(fd, [buf])
        except BlockingIOError:
            return 0
        except OSError as exc:
            if exc.errno == errno.EAGAIN:
                return 0
            raise TransportError(f"{self.port_name}: read failed: {_why(exc)}") from exc
        if n == 0:
            # readable but empty: the device went away (USB unplugged, pty closed)
            raise TransportError(f"{self.port_name}: device disconnected")
        if _tap.sink is not None:
            _tap.sink.record(self.port_name, "rx", buf[:n])
        return n

    def _read_into_pyserial(self, buf: memoryview, want: int, until: float) -> int:
        try:
            remaining = until - time.monotonic()
            self._serial.timeout = max(remaining, 0.0)
            data = self._serial.read(min(max(want, 1), len(buf)))
            waiting = self._serial.in_waiting
            if data and waiting:
                self._serial.timeout = 0
                data += self._serial.read(min(waiting, len(buf) - len(data)))
        except (serial.SerialException, OSError) as exc:
            raise TransportError(f"{self.port_name}: read failed: {_why(exc)}") from exc
        buf[: len(data)] = data
        if data and _tap.sink is not None:
            _tap.sink.record(self.port_name, "rx", data)
        return len(data)

    def _set_vmin(self, n: int) -> None:
        """Set termios VMIN (VTIME 0): ``select`` then reports the port readable only
        once ``n`` bytes are buffered. One ioctl, and only when ``n`` changes."""
        if n == self._vmin or self._fd is None:
            return
        try:
            if self._attrs is None or self._vmin is None:
                self._attrs = termios.tcgetattr(self._fd)
            attrs = self._attrs
            attrs[6][termios.VMIN] = n
            attrs[6][termios.VTIME] = 0
            termios.tcsetattr(self._fd, termios.TCSANOW, attrs)
        except (termios.error, OSError) as exc:
            raise TransportError(f"{self.port_name}: cannot set VMIN: {exc}") from exc
        self._vmin = n

    def read_exact(self, n: int, deadline: float) -> bytes:
        """Read up to ``n`` bytes, returning early only when ``deadline`` passes."""
        buf = bytearray()
        while len(buf) < n:
            chunk = self.read_some(deadline, n - len(buf))
            if not chunk:
                break
            buf += chunk
        return bytes(buf)

    def reset_input(self) -> None:
        """Discard whatever the port has received and not been read."""
        try:
            self._serial.reset_input_buffer()
        except (serial.SerialException, OSError) as exc:
            raise TransportError(f"{self.port_name}: flush failed: {_why(exc)}") from exc

    def restore_line_settings(self) -> None:
        """Put VMIN back to 1, as pyserial leaves a port.

        termios settings belong to the tty, not to one descriptor: another program
        with the same port open (a second client on a simulator's pty, a monitor)
        would otherwise see it readable only once the last wait's byte count is in.
        """
        if self._fd is not None and self._serial.is_open:
            self._set_vmin(1)

    def close(self) -> None:
        """Close the port (idempotent), leaving its line settings as they were found."""
        if self._serial.is_open:
            self.restore_line_settings()
            self._serial.close()

    def __enter__(self) -> SerialPort:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _why(exc: BaseException) -> str:
    text = str(exc)
    if "No such file" in text or "Errno 2" in text:
        return "no such device (is it plugged in, is the simulator running?)"
    if "Errno 13" in text:
        return "permission denied (add yourself to the 'dialout' group)"
    if "exclusively lock" in text or "Errno 11" in text:
        return "port is in use by another program"
    return text
