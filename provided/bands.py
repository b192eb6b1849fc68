"""The expected bands: what each method reaches with its default settings, their one home.

A band bounds the mean episode length over 100 held-out episodes of every training seed it
names, on every MKL instruction set it names (`MKL_ENABLE_INSTRUCTIONS`; "native" is the
variable unset). The course staff's bench_bands measures them and records the figures
beside it. This table is read by the README's table (tests check
it), the health checks after a run (experiments/health.py) and the benchmark's verdicts.
Torch-free.
"""

from __future__ import annotations

from dataclasses import dataclass

from provided.settings import defaults

ISAS = ("native", "AVX2", "SSE4_2")  # MKL's code paths the bands are measured on


@dataclass(frozen=True)
class Band:
    """Where one method's mean episode lengths lie on one env, with the default settings.

    Attributes:
        method, env: the method and the env ("dagger", "hard").
        final: (low, high) of the last round's mean (BC and flow: their one round); None is
            no bound.
        seeds: the training seeds it is measured on.
        isas: the instruction sets it is measured on (see ISAS).
        first: DAgger only: (low, high) of round 1, which is BC on its demonstrations.
        max_drop: DAgger only: no round more than this below the one before.
    """

    method: str
    env: str
    final: tuple
    seeds: tuple
    isas: tuple = ISAS
    first: tuple | None = None
    max_drop: float | None = None

    @property
    def name(self) -> str:
        """How the benchmark and its record call it: "dagger_hard"."""
        return f"{self.method}_{self.env}"

    def holds(self, means: list[float]) -> bool:
        """Whether one seed's means, one per round, lie in the band."""
        drops = [before - after for before, after in zip(means, means[1:])]
        return (within(means[-1], self.final)
                and (self.first is None or within(means[0], self.first))
                and (self.max_drop is None or all(drop <= self.max_drop for drop in drops)))

    def expected(self) -> str:
        """The band in words, as the README's table gives it."""
        if self.first is None:
            return in_words(self.final)
        text = (f"round 1 {in_words(self.first)}, round {defaults(self.method, self.env).rounds} "
                f"{in_words(self.final)}")
        if self.max_drop is not None:
            text += f", no round more than {self.max_drop:g} below the one before"
        return text


BANDS = (
    Band("bc_reg", "hard", final=(150, 450), seeds=tuple(range(10))),  # it fails, by design
    Band("bc_reg", "easy", final=(950, None), seeds=tuple(range(5))),
    # A round can dip: seed 4 falls 188 (827 -> 639 at round 3) on a 2-core AMD EPYC without
    # AVX-512, where MKL takes one code path whatever MKL_ENABLE_INSTRUCTIONS says; the
    # record's three paths fall at most 48 (the staff notes, "Bands and speed").
    Band("dagger", "hard", first=(150, 450), final=(980, None), max_drop=200,
         seeds=tuple(range(10))),
    Band("bc_flow", "hard", final=(950, None), seeds=tuple(range(5))),
)


def band_of(method: str, env: str) -> Band | None:
    """The band of `method` on `env`, or None where none is expected."""
    return next((b for b in BANDS if (b.method, b.env) == (method, env)), None)


def within(value: float, bounds: tuple) -> bool:
    low, high = bounds
    return (low is None or low <= value) and (high is None or value <= high)


def in_words(bounds: tuple) -> str:
    """(150, 450) -> "150 to 450"; (950, None) -> "950 or more"; (None, 450) -> "at most 450"."""
    low, high = bounds
    if high is None:
        return f"{low:g} or more"
    if low is None:
        return f"at most {high:g}"
    return f"{low:g} to {high:g}"
