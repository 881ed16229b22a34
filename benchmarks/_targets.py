"""Target bookkeeping shared by the benchmarks: PASS/MISS lines and the closing counts.

Every target is one of two kinds, and says which when it is recorded:

load-independent (``timing=False``)
    Accuracy, correctness, coverage and counts: the same on a loaded machine as on an idle one
    (the simulated devices run in lockstep, the Monte Carlo runs are seeded). A miss is a
    regression; ``--check-accuracy`` fails on these alone, which is what the test suite runs.
timing (``timing=True``)
    Wall-clock speeds, ratios of speeds and time budgets: they move with the machine's load
    (other jobs on a shared 2-core machine halve a ratio), so they are printed and counted but
    only ``--check`` fails on them.
"""

from __future__ import annotations

from dataclasses import dataclass

SUMMARY_UNTIMED = "load-independent targets"  # the summary lines' labels, which tests read
SUMMARY_TIMING = "timing targets"


@dataclass(frozen=True)
class Target:
    """One target's outcome as printed."""

    name: str
    ok: bool
    detail: str
    timing: bool


class Targets:
    """The targets of one benchmark run, in the order they were checked."""

    def __init__(self) -> None:
        self.results: list[Target] = []

    def __call__(self, name: str, ok: bool, detail: str, *, timing: bool) -> None:
        """Record and print one target; ``timing`` has no default, so each target is classed
        where it is written."""
        self.results.append(Target(name, bool(ok), detail, timing))
        print(f"  [{'PASS' if ok else 'MISS'}] {'(timing) ' if timing else ''}{name}: {detail}")

    def finish(self, check: bool = False, check_accuracy: bool = False) -> int:
        """Print how many targets were met, in all and of each kind; the exit status.

        Parameters
        ----------
        check : bool
            Exit status 1 if any target was missed.
        check_accuracy : bool
            Exit status 1 if a load-independent target was missed (timing targets are ignored).
        """
        missed = [t for t in self.results if not t.ok]
        print(f"\n{len(self.results) - len(missed)} of {len(self.results)} targets met" +
              ("" if not missed else ": missed " + "; ".join(t.name for t in missed)))
        for label, timing in ((SUMMARY_UNTIMED, False), (SUMMARY_TIMING, True)):
            kind = [t for t in self.results if t.timing == timing]
            print(f"{label}: {sum(t.ok for t in kind)} of {len(kind)} met" +
                  (" (not checked by --check-accuracy)" if timing else ""))
        untimed_missed = any(not t.timing for t in missed)
        return 1 if (check and missed) or (check_accuracy and untimed_missed) else 0

    @staticmethod
    def add_arguments(ap) -> None:
        """The ``--check`` and ``--check-accuracy`` options of every benchmark."""
        ap.add_argument("--check", action="store_true", help="exit 1 if any target is missed")
        ap.add_argument("--check-accuracy", action="store_true",
                        help="exit 1 if a load-independent target (accuracy, correctness, "
                             "coverage, counts) is missed; timing targets are only reported")
