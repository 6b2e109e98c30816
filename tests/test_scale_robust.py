"""hil design robust: plant variants, their predicted figures (checked against the
independently computed facts of design.md), the summary, and the emulated runs."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hil import paper_values
from hil.cli import main
from hil.design import load_plant
from hil.design.designfile import load_design
from hil.design.predict_dt import BenchTiming
from hil.design.robust import (
    RobustCommon,
    parse_vary,
    plant_variant,
    sample_variants,
    variant_figures,
)
from hil.design.variants import resonance
from hil.errors import DesignError

REPO = Path(__file__).resolve().parents[1]
PLANT = REPO / "designs" / "stage-paper.yaml"
DESIGN = REPO / "designs" / "paper-pi-dpf.yaml"
G = paper_values.GAINS["pi+dpf"]


def _common() -> RobustCommon:
    return RobustCommon(load_plant(PLANT), G["g"], G["tau_s"], G["kp"], G["ki"],
                        BenchTiming(5e-5))


def test_nominal_variant_matches_the_sampled_loop_facts() -> None:
    row = variant_figures(_common(), {"gain_scale": 1.0})
    assert row["error"] is None and row["stable"] and row["stable_continuous"]
    # design.md: sampled loop, one sample of computation delay: peak 1.08 dB, e_m 1.83 %
    assert row["peak_db"] == pytest.approx(1.08, abs=0.01)
    assert row["e_m_100hz_pct"] == pytest.approx(1.83, abs=0.01)
    assert row["flat_band_hz"] < row["bandwidth_hz"]


def test_variant_parameters_do_what_they_say() -> None:
    plant = load_plant(PLANT)
    nom = resonance(plant)
    v = plant_variant(plant, {"resonance_hz": 1200.0, "damping_scale": 0.5, "gain_scale": 1.2})
    r = resonance(v)
    assert r.natural_hz == pytest.approx(1200.0, rel=1e-9)
    assert r.zeta == pytest.approx(0.5 * resonance(plant_variant(
        plant, {"resonance_hz": 1200.0})).zeta, rel=1e-9)
    assert v.dc_gain() == pytest.approx(1.2 * plant.dc_gain(), rel=1e-12)
    assert resonance(plant_variant(plant, {"damping_scale": 2.0})).natural_hz == \
        pytest.approx(nom.natural_hz, rel=1e-9)


def test_stability_flips_where_the_loop_stability_check_says() -> None:
    from hil.design import loop_stable, move_resonance

    c = _common()
    for kind, key in (("continuous", "stable_continuous"), ("discrete", "stable")):
        def ok(s: float, kind: str = kind) -> bool:
            return loop_stable(kind, move_resonance(c.plant, s), c.g, c.tau_s, c.kp, c.ki,
                               c.timing)
        lo, hi = 0.2, 1.0                   # unstable at 0.2, stable at 1: bisect the edge
        assert ok(hi) and not ok(lo)
        while hi - lo > 1e-4:
            mid = 0.5 * (lo + hi)
            lo, hi = (lo, mid) if ok(mid) else (mid, hi)
        edge = hi
        assert variant_figures(c, {"resonance_scale": edge * 1.01})[key] is True
        assert variant_figures(c, {"resonance_scale": edge * 0.99})[key] is False


def test_a_variant_that_cannot_be_built_is_a_row_with_its_error() -> None:
    row = variant_figures(_common(), {"damping_scale": 8.0})   # zeta 1.26: no pair left
    assert row["stable"] is None and "no complex pole pair" in row["error"]


@pytest.mark.parametrize("text, match", [
    ("resonance_hz=1800:1000", "A <= B"),
    ("q=1:2", "NAME one of"),
    ("gain_scale=0:1", "must be > 0"),
    ("resonance_hz=1:2,resonance_scale=1:2", "not both"),
])
def test_bad_vary_is_one_clear_error(text: str, match: str) -> None:
    with pytest.raises(DesignError, match=match):
        parse_vary(text)


def test_sampling_is_seeded_and_grid_is_full_factorial() -> None:
    vary = parse_vary("resonance_hz=1000:1800,gain_scale=0.8:1.2")
    a = sample_variants(vary, samples=5, seed=3)
    assert a == sample_variants(vary, samples=5, seed=3) != sample_variants(vary, 5, seed=4)
    assert all(1000 <= v["resonance_hz"] <= 1800 for v in a)
    g = sample_variants(vary, grid=3)
    assert len(g) == 9 and {v["gain_scale"] for v in g} == {0.8, 1.0, 1.2}


def test_cli_robust_summary_and_worst_cases(tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "r.parquet"
    argv = ["design", "robust", "--design", str(DESIGN), "--vary",
            "resonance_hz=900:1800,gain_scale=0.8:1.2", "--grid", "3", "--workers", "0",
            "--out", str(out), "--plot", str(tmp_path), "--json"]
    assert main(argv) == 0
    res = json.loads(capsys.readouterr().out)
    s = res["summary"]
    assert s["variants"] == 9 and s["errors"] == 0
    # each row's figures are variant_figures of that variant, and the worst GM is their min
    import pyarrow.parquet as pq
    rows = pq.read_table(out).to_pylist()
    stable = [r for r in rows if r["stable"]]
    assert s["stable_fraction"] == pytest.approx(len(stable) / 9)
    gm = min(stable, key=lambda r: r["gm_db"])
    assert s["worst"]["gm_db"]["value"] == gm["gm_db"]
    assert s["worst"]["gm_db"]["at"] == {"resonance_hz": gm["resonance_hz"],
                                         "gain_scale": gm["gain_scale"]}
    assert s["worst"]["e_m_100hz_pct"]["value"] == max(r["e_m_100hz_pct"] for r in stable)
    assert (tmp_path / "robust-pm_deg.png").stat().st_size > 1000


def test_emulated_runs_agree_with_their_prediction(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["design", "robust", "--design", str(DESIGN), "--vary", "resonance_hz=1400:1600",
            "--samples", "2", "--emulate", "--workers", "0", "--json"]
    assert main(argv) == 0
    s = json.loads(capsys.readouterr().out)["summary"]
    worst = s["worst"]
    # hysteresis, noise and quantisation add a little to the linear loop's e_m
    em_pred = worst["e_m_100hz_pct"]["value"]
    em_emul = worst["e_m_emulated_pct"]["value"]
    assert np.isfinite(em_emul) and 0.5 * em_pred < em_emul < 2.0 * em_pred + 0.5


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_predicted_em_and_flat_band_agree_with_independent_methods(seed: int) -> None:
    """e_m from the harmonics == e_m of the closed-loop recurrence run to steady state
    (shift search by hil.review.signals.best_shift); the flat band == a dense grid's."""
    from hil.design.predict_dt import closed_loop, discrete_model
    from hil.design.robust import flat_band_hz, predicted_em_pct
    from hil.review.signals import best_shift

    c = _common()
    vary = parse_vary("resonance_hz=1100:1800,damping_scale=0.6:1.8,gain_scale=0.85:1.15")
    for prm in sample_variants(vary, samples=2, seed=seed):
        p = plant_variant(c.plant, prm)
        cl = closed_loop(p, c.g, c.tau_s, c.kp, c.ki, c.timing)
        rho = cl.spectral_radius()
        assert rho < 1
        model = discrete_model(p, c.g, c.tau_s, c.timing)
        period = 200                                   # 100 Hz at 20 kHz
        settle = int(np.ceil(np.log(1e-13) / np.log(rho) / period)) + 1
        j = np.arange(period * (settle + 1))
        r = 1.0 - 2.0 * np.abs(2.0 * (j % period) / period - 1.0)
        y = cl.simulate(r)
        tr = best_shift(r[-period:], y[-period:], period)
        assert predicted_em_pct(model, c.kp, c.ki) == pytest.approx(tr.e_m_pct, rel=1e-6)
        w = np.logspace(0, np.log10(np.pi / c.timing.ts_s), 200_000)
        db = 20 * np.log10(np.abs(model.closed(c.kp, c.ki, w)))
        first = w[np.flatnonzero(np.abs(db) > 1.0)[0]] / (2 * np.pi)
        assert flat_band_hz(model, c.kp, c.ki) == pytest.approx(first, rel=1e-3)


def test_robust_without_bench_scores_the_loop_the_design_was_predicted_on(
        capsys: pytest.CaptureFixture[str]) -> None:
    """No --bench: the timing is the design file's predictions.bench, computation delay
    included (designs/paper-pi-dpf.yaml was predicted with none: e_m 2.23 %, design.md;
    with one sample it would be 1.83 %)."""
    d = load_design(DESIGN)
    bench = d.sections["predictions"]["bench"]
    assert bench["compute_delay_samples"] == 0
    argv = ["design", "robust", "--design", str(DESIGN), "--vary", "gain_scale=1:1",
            "--grid", "1", "--workers", "0", "--json"]
    assert main(argv) == 0
    em = json.loads(capsys.readouterr().out)["summary"]["worst"]["e_m_100hz_pct"]["value"]
    assert em == pytest.approx(2.23, abs=0.01)
