"""One endpoint syntax for every device: ``SCHEME:ADDRESS[?key=value&...]``.

The simulator prints endpoints in this form on its ``READY`` line, hand
profiles store them, and every driver accepts them, so a device is named the
same way whether it is a simulated pty or real hardware (the idea of
pyserial's ``serial_for_url`` and python-can's ``INTERFACE:CHANNEL`` strings):

=================================  ==============================================
``serial:/dev/ttyUSB0?baud=1000000``  a UART (USB adapter, a simulator's pty)
``/dev/ttyUSB0``                   shorthand for ``serial:/dev/ttyUSB0``
``serial:loop://``                 any pyserial URL after ``serial:``
``slcan:/dev/ttyACM0?bitrate=1000000``  CAN through a serial-line (slcan) adapter
``socketcan:can0``                 CAN on a Linux SocketCAN interface
``virtual:NAME``                   python-can's in-process virtual bus (tests)
``tcp://127.0.0.1:502?unit=1``     Modbus TCP
``rtu:/dev/ttyUSB1?baud=19200``    Modbus RTU on a UART
``unix:/run/handctl/hand.sock``    a Unix domain socket (simulator backdoor, daemon API)
=================================  ==============================================

Query parameters carry settings that belong to the endpoint (a baud rate
fixed by the device, a Modbus unit id); a driver uses them where its caller
gave no value and refuses a contradiction. Pure: no I/O here.

As in a URL, the address after ``SCHEME:`` is percent-encoded where it holds
characters of the syntax (``?``, ``%``, a space): ``unix:/tmp/my%20dir/x.sock``
names ``/tmp/my dir/x.sock``, and printing an endpoint encodes them, so a
printed endpoint always parses back to itself. A bare path (``/dev/ttyUSB0``) and
a pyserial URL are taken as they are.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from urllib.parse import parse_qsl, quote, unquote, urlencode

#: scheme -> what it names (for error messages and docs)
SCHEMES: dict[str, str] = {
    "serial": "a UART: serial:/dev/ttyUSB0 or a pyserial URL, serial:loop://",
    "slcan": "CAN through an slcan adapter: slcan:/dev/ttyACM0",
    "socketcan": "CAN on SocketCAN: socketcan:can0",
    "virtual": "python-can virtual bus: virtual:NAME",
    "tcp": "Modbus TCP: tcp://HOST:PORT",
    "rtu": "Modbus RTU on a UART: rtu:/dev/ttyUSB1",
    "unix": "a Unix domain socket: unix:/path/to.sock",
}
#: schemes that name a CAN bus (python-can interface names)
CAN_SCHEMES = ("slcan", "socketcan", "virtual")


class EndpointError(ValueError):
    """An endpoint string that cannot be understood; names it and the allowed forms."""

    def __init__(self, text: str, why: str) -> None:
        self.text = text
        self.why = why
        super().__init__(f"endpoint {text!r}: {why}")


@dataclass(frozen=True)
class Endpoint:
    """A parsed endpoint: scheme, address and settings.

    ``address`` is what the transport opens: a device path, a pyserial URL,
    a CAN channel, ``HOST:PORT`` for TCP, a socket path.
    """

    scheme: str
    address: str
    params: dict[str, str] = field(default_factory=dict)

    @classmethod
    def parse(cls, text: str) -> Endpoint:
        """Parse ``text``; :class:`EndpointError` names what is wrong and what is allowed."""
        if not isinstance(text, str) or not text.strip():
            raise EndpointError(str(text), "empty; expected SCHEME:ADDRESS, e.g. "
                                           "serial:/dev/ttyUSB0")
        text = text.strip()
        if text.startswith("/"):
            if "://" in text:  # as serial:...://...: the whole text is the port's name
                return cls("serial", text, {})
            body, query = _split_query(text)
            return cls("serial", body, _params(text, query))
        scheme, sep, rest = text.partition(":")
        if not sep:
            raise EndpointError(text, "no scheme; expected SCHEME:ADDRESS with SCHEME one of "
                                      + ", ".join(SCHEMES))
        if scheme not in SCHEMES:
            # A pyserial URL given without the serial: prefix (loop://, socket://...).
            if rest.startswith("//") and scheme in _PYSERIAL_SCHEMES:
                return cls("serial", text, {})
            raise EndpointError(text, f"unknown scheme {scheme!r}; allowed: "
                                      + "; ".join(SCHEMES.values()))
        if scheme == "serial" and "://" in rest:
            return cls("serial", rest, {})  # a pyserial URL keeps its own query syntax
        body, query = _split_query(rest)
        params = _params(text, query)
        if scheme == "tcp":
            if not body.startswith("//"):
                raise EndpointError(text, "expected tcp://HOST:PORT")
            body = body[2:]
            host, colon, port = body.rpartition(":")
            if (not colon or not host or not (port.isascii() and port.isdigit())
                    or not 0 < int(port) < 65536):
                raise EndpointError(text, "expected tcp://HOST:PORT with PORT 1-65535")
        if not body:
            raise EndpointError(text, f"no address after {scheme}:; expected {SCHEMES[scheme]}")
        return cls(scheme, unquote(body, errors="surrogateescape"), params)

    # -- views ----------------------------------------------------------------------
    @property
    def is_can(self) -> bool:
        """True for a python-can bus (slcan, socketcan, virtual)."""
        return self.scheme in CAN_SCHEMES

    @property
    def host_port(self) -> tuple[str, int]:
        """``(host, port)`` of a ``tcp://`` endpoint."""
        if self.scheme != "tcp":
            raise EndpointError(str(self), "not a tcp:// endpoint")
        host, _, port = self.address.rpartition(":")
        return host, int(port)

    def int_param(self, key: str, default: int | None = None) -> int | None:
        """Parameter ``key`` as an integer (``default`` when absent)."""
        value = self.params.get(key)
        if value is None:
            return default
        try:
            return int(value)
        except ValueError:
            raise EndpointError(str(self), f"parameter {key}={value!r} is not an integer"
                                ) from None

    def setting(self, key: str, given: int | None, default: int) -> int:
        """Reconcile a setting given by the caller with the endpoint's parameter.

        The caller's value wins only if the endpoint does not say otherwise: a
        contradiction (``baud=57600`` given for ``...?baud=1000000``) is an error,
        never a silent choice.
        """
        mine = self.int_param(key)
        if given is not None and mine is not None and given != mine:
            raise EndpointError(str(self), f"{key}={given} given, but the endpoint says "
                                           f"{key}={mine}")
        if given is not None:
            return given
        return mine if mine is not None else default

    def with_params(self, **params: object) -> Endpoint:
        """A copy with parameters added or replaced (``None`` removes one)."""
        merged = dict(self.params)
        for key, value in params.items():
            if value is None:
                merged.pop(key, None)
            else:
                merged[key] = str(value)
        return Endpoint(self.scheme, self.address, merged)

    def __str__(self) -> str:
        if self.scheme == "serial" and "://" in self.address:
            return f"serial:{self.address}"
        address = f"//{self.address}" if self.scheme == "tcp" else self.address
        # surrogateescape: a path from a non-UTF-8 command line prints as its bytes
        text = f"{self.scheme}:{quote(address, safe='/:@.-_~+', errors='surrogateescape')}"
        if self.params:
            text += "?" + urlencode(sorted(self.params.items()), errors="surrogateescape")
        return text


_PYSERIAL_SCHEMES = ("loop", "socket", "rfc2217", "spy", "alt", "hwgrep", "cp2110")


def _split_query(text: str) -> tuple[str, str]:
    body, _, query = text.partition("?")
    return body, query


def _params(text: str, query: str) -> dict[str, str]:
    if not query:
        return {}
    try:
        pairs = parse_qsl(query, keep_blank_values=True, strict_parsing=True,
                          errors="surrogateescape")
    except ValueError:
        raise EndpointError(text, f"bad parameters {query!r}; expected key=value&key=value"
                            ) from None
    return dict(pairs)


def format_endpoint(scheme: str, address: str, **params: object) -> str:
    """The endpoint string for ``scheme``/``address`` (what READY lines print)."""
    if scheme not in SCHEMES:
        raise EndpointError(f"{scheme}:{address}", f"unknown scheme {scheme!r}")
    return str(Endpoint(scheme, address, {k: str(v) for k, v in params.items()
                                          if v is not None}))
