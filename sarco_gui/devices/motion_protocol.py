"""The motion controller's line protocol (docs/protocols.md): encoding, parsing, framing.

Every line is ASCII, ends in ``\\n`` and carries a CRC-8 so a corrupted line is detected::

    host → controller   #<seq> <COMMAND> [ARG ...]*<crc>
    controller → host   #<seq> OK [VALUE ...]*<crc>
                        #<seq> ERR <CODE> <text>*<crc>
                        !S <tick> <t_ms> <z> <r> <theta> <psi> <vz> <vr> <vtheta> <vpsi> <flags>
                           <fault>*<crc>                                   (status, ≥ 100 Hz)

``seq`` (0 – 255, wrapping) pairs a reply with its command; ``tick`` counts status lines, so a
gap shows a lost line. ``crc`` is CRC-8 (polynomial 0x07) of the bytes between the first
character and the ``*``, as two hex digits. Anything else raises :class:`ProtocolError`.
"""

from __future__ import annotations

from dataclasses import dataclass

from sarco_gui.errors import ProtocolError

__all__ = ["AXES", "FLAGS", "LineFramer", "Reply", "Status", "crc8", "encode", "parse_line"]

AXES = ("z", "r", "theta", "psi")
MAX_LINE = 200
# Status flag bits.
FLAGS = {"enabled": 0x01, "homed": 0x02, "moving": 0x04, "fault": 0x08, "estop": 0x10,
         "homing": 0x20, "limit_z": 0x100, "limit_r": 0x200, "limit_theta": 0x400,
         "limit_psi": 0x800}


def _crc_table() -> list[int]:
    table = []
    for b in range(256):
        c = b
        for _ in range(8):
            c = ((c << 1) ^ 0x07) & 0xFF if c & 0x80 else (c << 1) & 0xFF
        table.append(c)
    return table


_TABLE = _crc_table()


def crc8(data: bytes) -> int:
    """CRC-8/SMBUS (polynomial 0x07, initial value 0, no reflection)."""
    c = 0
    for b in data:
        c = _TABLE[c ^ b]
    return c


def encode(body: str) -> bytes:
    """Frame a line body (``"#12 MOVE theta=-40"`` or ``"!S ..."``) with its CRC and newline."""
    raw = body.encode("ascii")
    return raw + b"*%02X\n" % crc8(raw[1:])


@dataclass(frozen=True)
class Reply:
    seq: int
    ok: bool
    words: tuple[str, ...]  # values after OK, or (code, text...) after ERR

    @property
    def error_code(self) -> str:
        return "" if self.ok else self.words[0]

    @property
    def message(self) -> str:
        return " ".join(self.words[1:] if not self.ok else self.words)


@dataclass(frozen=True)
class Command:
    seq: int
    name: str
    args: tuple[str, ...]


@dataclass(frozen=True)
class Status:
    """One status line: positions (mm, degrees), velocities (per second), flags, fault code."""

    tick: int
    t_ms: int
    z_mm: float
    r_mm: float
    theta_deg: float
    psi_deg: float
    vz_mm_s: float
    vr_mm_s: float
    vtheta_deg_s: float
    vpsi_deg_s: float
    flags: int
    fault: str

    def flag(self, name: str) -> bool:
        return bool(self.flags & FLAGS[name])

    def position(self, axis: str) -> float:
        return {"z": self.z_mm, "r": self.r_mm, "theta": self.theta_deg,
                "psi": self.psi_deg}[axis]


def _checked_body(line: bytes) -> str:
    if len(line) > MAX_LINE:
        raise ProtocolError(f"line longer than {MAX_LINE} bytes")
    line = line.rstrip(b"\r\n")
    star = line.rfind(b"*")
    if star < 1 or len(line) - star != 3:
        raise ProtocolError(f"line without a checksum: {line[:40]!r}")
    body, crc_txt = line[:star], line[star + 1:]
    try:
        crc = int(crc_txt, 16)
        text = body.decode("ascii")
    except (ValueError, UnicodeDecodeError):
        raise ProtocolError(f"unreadable line: {line[:40]!r}") from None
    if crc != crc8(body[1:]):
        raise ProtocolError(f"checksum mismatch in {line[:40]!r}")
    if not text.isprintable():
        raise ProtocolError(f"control characters in {line[:40]!r}")
    return text


def _seq(word: str) -> int:
    if not word.isdigit() or not 0 <= int(word) <= 255:
        raise ProtocolError(f"bad sequence number {word!r}")
    return int(word)


def parse_line(line: bytes) -> Reply | Status | Command:
    """Parse one framed line (with or without its newline).

    Raises
    ------
    ProtocolError
        Bad checksum, unknown line type, wrong number or format of fields.
    """
    text = _checked_body(line)
    words = text.split()
    if not words:
        raise ProtocolError("empty line")
    head = words[0]
    if head == "!S":
        if len(words) != 13:
            raise ProtocolError(f"status line with {len(words) - 1} fields, expected 12")
        try:
            nums = [float(w) for w in words[3:11]]
            st = Status(int(words[1]), int(words[2]), *nums, int(words[11], 16), words[12])
        except ValueError:
            raise ProtocolError(f"bad number in status line {text[:40]!r}") from None
        if not all(map(_finite, nums)):
            raise ProtocolError("non-finite value in status line")
        return st
    if head.startswith("#"):
        seq = _seq(head[1:])
        if len(words) < 2:
            raise ProtocolError(f"line #{seq} has no verb")
        verb = words[1]
        if verb == "OK":
            return Reply(seq, True, tuple(words[2:]))
        if verb == "ERR":
            if len(words) < 3:
                raise ProtocolError(f"error reply #{seq} without a code")
            return Reply(seq, False, tuple(words[2:]))
        if not verb.isalpha() or not verb.isupper():
            raise ProtocolError(f"bad command word {verb!r}")
        return Command(seq, verb, tuple(words[2:]))
    raise ProtocolError(f"unknown line type {head[:10]!r}")


def _finite(x: float) -> bool:
    return x == x and abs(x) != float("inf")


class LineFramer:
    """Split a byte stream into lines; never holds more than ``MAX_LINE`` bytes of one line.

    ``feed`` returns complete lines; an over-long line is dropped up to its newline and counted
    in ``overflows`` (the caller then sees the next good line), so garbage cannot make it grow
    or hang.
    """

    def __init__(self) -> None:
        self._buf = bytearray()
        self._skipping = False
        self.overflows = 0

    def feed(self, data: bytes) -> list[bytes]:
        lines = []
        chunks = data.split(b"\n")
        for i, chunk in enumerate(chunks):
            last = i == len(chunks) - 1
            if self._skipping:
                if not last:
                    self._skipping = False
                continue
            self._buf += chunk
            if len(self._buf) > MAX_LINE:
                self._buf.clear()
                self.overflows += 1
                self._skipping = last
                continue
            if not last:
                if self._buf:
                    lines.append(bytes(self._buf))
                self._buf.clear()
        return lines
