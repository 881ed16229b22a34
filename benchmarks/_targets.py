"""Target bookkeeping shared by the benchmarks: PASS/MISS lines and the closing count."""

from __future__ import annotations


class Targets:
    def __init__(self) -> None:
        self.results: list[tuple[str, bool, str]] = []

    def __call__(self, name: str, ok: bool, detail: str) -> None:
        self.results.append((name, ok, detail))
        print(f"  [{'PASS' if ok else 'MISS'}] {name}: {detail}")

    def finish(self, check: bool) -> int:
        """Print how many targets were met; the exit status for ``--check``."""
        missed = [r for r in self.results if not r[1]]
        print(f"\n{len(self.results) - len(missed)} of {len(self.results)} targets met" +
              ("" if not missed else ": missed " + "; ".join(m[0] for m in missed)))
        return 1 if (check and missed) else 0
