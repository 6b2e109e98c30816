"""The shared foundation: YAML numbers, plant loading, fractional delay, loop records."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hil import yamlio
from hil.design.fracdelay import delay_taps
from hil.design.plant import load_plant
from hil.errors import PlantError
from hil.log import schema as loopschema

ROOT = Path(__file__).resolve().parents[1]


def test_yaml_takes_engineers_floats() -> None:
    d = yamlio.loads("a: 1.699e7\nb: -1.699e+07\nc: 3\nd: .5\ne: 1e-4\nf: text\n")
    assert d == {"a": 1.699e7, "b": -1.699e7, "c": 3, "d": 0.5, "e": 1e-4, "f": "text"}
    assert isinstance(d["c"], int)


def test_paper_plant_poles_and_gain() -> None:
    p = load_plant(ROOT / "designs/stage-paper.yaml")
    assert p.order == 3
    assert p.dc_gain() == pytest.approx(0.736, abs=5e-4)
    poles = p.poles()
    assert poles[0] == pytest.approx(-1556.885 + 9768.712j, abs=1e-3)
    assert poles[2] == pytest.approx(-3548.229, abs=1e-3)


def test_plant_roundtrip(tmp_path: Path) -> None:
    from hil.design.plant import save_plant

    p = load_plant(ROOT / "designs/stage-paper.yaml")
    save_plant(p, tmp_path / "p.yaml")
    q = load_plant(tmp_path / "p.yaml")
    np.testing.assert_array_equal(p.num, q.num)
    np.testing.assert_array_equal(p.den, q.den)


def test_improper_plant_names_file_and_key(tmp_path: Path) -> None:
    f = tmp_path / "bad.yaml"
    f.write_text("num: [1, 2, 3]\nden: [1, 5]\n")
    with pytest.raises(PlantError, match=r"bad\.yaml: key 'num': expected a proper G"):
        load_plant(f)


def test_linear_fractional_delay_reads_a_ramp_exactly() -> None:
    taps = delay_taps(2.1721e-4, 5e-5)
    y = np.arange(20.0)  # y[k] = k: a ramp, which linear interpolation reproduces
    k = 19
    val = sum(t * y[k - taps.first - i] for i, t in enumerate(taps.taps))
    assert val == pytest.approx(k - 2.1721e-4 / 5e-5, abs=1e-12)


def test_cubic_fractional_delay_reads_a_cubic_exactly() -> None:
    taps = delay_taps(2.1721e-4, 5e-5, order=3)
    k = np.arange(30.0)
    y = 0.01 * k**3 - k**2 + 3.0
    d = 2.1721e-4 / 5e-5
    val = float(np.dot(taps.taps, y[29 - taps.first - np.arange(4)]))
    assert val == pytest.approx(0.01 * (29 - d) ** 3 - (29 - d) ** 2 + 3.0, rel=1e-10)


def test_loop_record_roundtrip() -> None:
    b = loopschema.pack_loop(7, 350000, 1.0, 0.9, 0.1, 0.2, -0.05, 0.15, 6.7, 6.1, 3, 0)
    arr = loopschema.unpack_loop(b + b)
    assert arr.shape == (2,)
    assert int(arr["k"][1]) == 7 and float(arr["u_dpf"][0]) == -0.05
    assert int(arr["flags"][0]) == 3
