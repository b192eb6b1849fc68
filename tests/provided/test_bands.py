"""The expected bands, their one home (provided/bands.py): the README's table gives them,
and every figure the benchmark recorded (benchmarks/measured_bands.py) lies in them."""

import re

import pytest

from benchmarks.bench_bands import conditions
from benchmarks.measured_bands import MEASURED, MEASURED_WITH
from provided import ROOT
from provided.bands import BANDS, ISAS, band_of

README = ROOT / "README.md"


def readme_bands() -> dict:
    """The README's "what each problem should reach" table: {(method, env): expected}."""
    rows = re.findall(r"^\| `(\w+)`, (\w+) \| ([^|]+) \|", README.read_text(), re.M)
    return {(method, env): expected.strip() for method, env, expected in rows}


def test_the_readme_table_gives_every_band_as_the_table_has_it():
    want = {(band.method, band.env): band.expected() for band in BANDS}
    assert readme_bands() == want, (
        "README.md's table of what each problem should reach must say what provided/bands.py "
        "says; change both together")


@pytest.mark.parametrize("band", BANDS, ids=lambda band: band.name)
def test_every_band_is_measured_on_its_seeds_and_instruction_sets_and_holds_there(band):
    for isa in band.isas:
        means = MEASURED.get((isa, band.name))
        assert means is not None and len(means) == len(band.seeds), (
            f"{band.name} on {isa}: benchmarks/measured_bands.py has no figures for seeds "
            f"{band.seeds[0]}-{band.seeds[-1]}; run python -m benchmarks.bench_bands --runs "
            f"{band.name} --isa {isa} --record")
        outside = [seed for seed, m in zip(band.seeds, means) if not band.holds(m)]
        assert not outside, (f"{band.name} on {isa}: seeds {outside} lie outside the band "
                             f"({band.expected()})")


def test_the_recorded_figures_were_measured_under_todays_conditions():
    now = conditions()
    changed = [f"{key} = {MEASURED_WITH.get(key)!r}, now {now.get(key)!r}"
               for key in sorted(set(now) | set(MEASURED_WITH))
               if MEASURED_WITH.get(key) != now.get(key)]
    assert not changed, (
        "benchmarks/measured_bands.py was measured under other conditions, so its figures no "
        "longer say whether the bands hold: " + "; ".join(changed) + ". Rerun python -m "
        "benchmarks.bench_bands --record (about 20 minutes on 2 cores) and check the bands")


def test_nothing_is_recorded_without_a_band():
    for isa, name in MEASURED:
        band = next((b for b in BANDS if b.name == name), None)
        assert isa in ISAS and band is not None and isa in band.isas, (isa, name)


def test_a_dagger_seed_holds_only_with_every_part_of_its_band():
    band = band_of("dagger", "hard")
    assert band.holds([300, 600, 1000, 990, 1000])
    assert not band.holds([500, 600, 1000, 990, 1000]), "round 1 too good for BC"
    assert not band.holds([300, 600, 1000, 940, 1000]), "a drop of 60"
    assert not band.holds([300, 600, 1000, 1000, 970]), "the last round short"
    assert band_of("bc_reg", "hard").holds([449]) and not band_of("bc_reg", "hard").holds([451])
    assert band_of("bc_reg", "drift") is None
