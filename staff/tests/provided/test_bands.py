"""The expected bands, their one home (provided/bands.py): the README's table gives them,
and every figure the benchmark recorded (provided/measured_bands.py) lies in them."""

import re

import pytest

from experiments.knobs import changed_since_recorded, conditions
from provided.measured_bands import MEASURED
from experiments.knobs import line_of
from provided import ROOT
from provided.bands import BANDS, ISAS, band_of

README = ROOT / "README.md"


def readme_bands() -> dict:
    """The README's "what each problem should reach" table: {(method, env): expected}."""
    rows = re.findall(r"^\| `(\w+)`, (\w+) \| ([^|]+) \|", README.read_text(), re.M)
    return {(method, env): expected.strip() for method, env, expected in rows}


def test_the_readme_table_gives_every_band_as_the_table_has_it():
    said = readme_bands()
    wrong = [f"{line_of('README.md', f'| `{band.method}`, {band.env} |')} says "
             f"{said.get((band.method, band.env))!r}: write {band.expected()!r}"
             for band in BANDS if said.get((band.method, band.env)) != band.expected()]
    assert not wrong and len(said) == len(BANDS), (
        "README.md's table of what each problem should reach must say what provided/bands.py "
        "says (the bands and the default rounds): " + "; ".join(wrong))


@pytest.mark.parametrize("band", BANDS, ids=lambda band: band.name)
def test_every_band_holds_where_it_was_measured_under_todays_constants(band):
    changed = changed_since_recorded(band)
    if changed:
        pytest.skip(f"{band.name}: provided/measured_bands.py was not measured under these "
                    f"constants ({'; '.join(changed)}): python -m pytest -m lesson guards the "
                    f"lesson now, and python -m staff.benchmarks.bench_bands --record (about 20 "
                    f"minutes on 2 cores) measures the band again")
    for isa in band.isas:
        means = MEASURED.get((isa, band.name))
        assert means is not None and len(means) == len(band.seeds), (
            f"{band.name} on {isa}: provided/measured_bands.py has no figures for seeds "
            f"{band.seeds[0]}-{band.seeds[-1]}; run python -m staff.benchmarks.bench_bands --bands "
            f"{band.name} --isa {isa} --record")
        outside = [seed for seed, m in zip(band.seeds, means) if not band.holds(m)]
        assert not outside, (f"{band.name} on {isa}: seeds {outside} lie outside the band "
                             f"({band.expected()}, provided/bands.py), measured under today's "
                             f"constants: the band or the method changed")


def test_a_band_is_stale_exactly_when_a_constant_or_its_settings_changed(monkeypatch):
    import provided.chunks

    today = conditions()
    band, other = band_of("dagger", "hard"), band_of("bc_reg", "hard")
    assert changed_since_recorded(band, today) == []
    other_settings = {**today["settings"], other.name: "{}"}
    assert changed_since_recorded(band, {**today, "settings": other_settings}) == [], (
        "another band's settings do not make this one stale")
    assert changed_since_recorded(other, {**today, "settings": other_settings}) != []
    monkeypatch.setattr(provided.chunks, "EXECUTE_STEPS", provided.chunks.EXECUTE_STEPS + 1)
    assert [line.split(" ")[0] for line in changed_since_recorded(band, today)] == [
        "EXECUTE_STEPS"], "named as experiments/knobs.py names it, with its home"


def test_nothing_is_recorded_without_a_band():
    for isa, name in MEASURED:
        band = next((b for b in BANDS if b.name == name), None)
        assert isa in ISAS and band is not None and isa in band.isas, (isa, name)


def test_a_dagger_seed_holds_only_with_every_part_of_its_band():
    band = band_of("dagger", "hard")
    assert band.holds([300, 600, 1000, 990, 1000])
    assert not band.holds([500, 600, 1000, 990, 1000]), "round 1 too good for BC"
    top = 1000 - 50
    assert band.holds([300, top, top - band.max_drop + 10, 1000, 1000]), "a drop within"
    assert not band.holds([300, top, top - band.max_drop - 10, 1000, 1000]), "a drop beyond"
    assert not band.holds([300, 600, 1000, 1000, 970]), "the last round short"
    assert band_of("bc_reg", "hard").holds([449]) and not band_of("bc_reg", "hard").holds([451])
    assert band_of("bc_reg", "drift") is None
