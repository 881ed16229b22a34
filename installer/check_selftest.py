"""Judge a ``sarco-gui --self-test`` run as CI does: its exit status, its one line, and that it
left nothing in its temporary folder.

    python installer/check_selftest.py STATUS VERDICT_FILE [TMPDIR [KEEP...]]

STATUS is the self-test's exit status, VERDICT_FILE holds what it printed on stdout. Passes
(exit 0, one line "check: ...") when the status is 0, the output is exactly one line of the
form ``sarco-gui self-test: PASS (Qt ..., devices 4/4, window drawn, scan done, N frames,
session read back, auto thickness T mm) in S s`` with N ≥ 20 (5° of sweep at 10 frames a
second) and T within 1 mm of the bean curd block's 12.7 mm, and TMPDIR (if given) holds
nothing but the KEEP names. Otherwise exit 1 and one line that says what is wrong.

installer/build.sh runs it on the frozen bundle (offscreen and under X); .ci/run runs it on
the source tree when the bundle cannot be built here. Standard library only: it runs beside a
bundle in an empty environment.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

PASS = re.compile(r"^sarco-gui self-test: PASS \(Qt (\w+), devices 4/4, window drawn, "
                  r"scan done, (\d+) frames, session read back, auto thickness (\d+\.\d) mm\) "
                  r"in \d+ s$")
MIN_FRAMES = 20
BLOCK_MM, BLOCK_TOL_MM = 12.7, 1.0


def judge(status: int, output: str, tmpdir: Path | None = None,
          keep: tuple[str, ...] = ()) -> str | None:
    """None if the run passed, else what is wrong (one line)."""
    lines = output.splitlines()
    if status != 0:
        return f"exit status {status}: {lines[-1] if lines else '(nothing printed)'}"
    if len(lines) != 1:
        return f"{len(lines)} lines printed, not one: {output[:300]!r}"
    m = PASS.match(lines[0])
    if not m:
        return f"not a PASS line: {lines[0]}"
    frames, thickness = int(m.group(2)), float(m.group(3))
    if frames < MIN_FRAMES:
        return f"{frames} frames recorded, fewer than {MIN_FRAMES}: {lines[0]}"
    if abs(thickness - BLOCK_MM) >= BLOCK_TOL_MM:
        return f"auto thickness {thickness} mm, not the block's {BLOCK_MM} mm: {lines[0]}"
    if tmpdir is not None:
        left = sorted(p.name for p in tmpdir.iterdir() if p.name not in keep)
        if left:
            return f"left behind in its temporary folder {tmpdir}: {', '.join(left)}"
    return None


def main(argv: list[str]) -> int:
    if len(argv) < 2:
        print(__doc__.split("\n\n")[1], file=sys.stderr)
        return 2
    status, output = int(argv[0]), Path(argv[1]).read_text(encoding="utf-8", errors="replace")
    tmpdir = Path(argv[2]) if len(argv) > 2 else None
    wrong = judge(status, output, tmpdir, tuple(argv[3:]))
    if wrong:
        print(f"check: self-test FAILED: {wrong}")
        return 1
    print(f"check: self-test passed: {output.strip()}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
