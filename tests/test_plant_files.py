"""Every kind of bad plant file gets one PlantError naming the file and the key;
the CLI exits 2 with one line on stderr and no traceback."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hil.cli import main
from hil.design.plant import load_plant
from hil.errors import PlantError

ROOT = Path(__file__).resolve().parents[1]
HIL = ROOT / ".venv" / "bin" / "hil"

BAD = {
    # name: (file text, regex the error must match after the file name)
    "missing": ("den: [1, 2]\n", r"missing key 'num'"),
    "unknown": ("num: [1]\nden: [1, 2]\ngain: 3\n", r"unknown key 'gain'"),
    "unknown-nested": ("num: [1]\nden: [1, 2]\nunits: {input: V, outptu: V}\n",
                       r"unknown key 'units\.outptu'"),
    "non-number": ("num: [1, abc]\nden: [1, 2, 3]\n", r"key 'num\[1\]': expected a finite number"),
    "nan": ("num: [1, .nan]\nden: [1, 2, 3]\n", r"key 'num\[1\]': expected a finite number"),
    "inf": ("num: [1]\nden: [1, .inf, 3]\n", r"key 'den\[1\]': expected a finite number"),
    "zero-leading-den": ("num: [1]\nden: [0, 2, 3]\n",
                         r"key 'den': expected a nonzero leading coefficient"),
    "improper": ("num: [1, 2, 3]\nden: [1, 2]\n", r"key 'num': expected a proper G"),
    "order-0": ("num: [1]\nden: [1]\n", r"key 'den': expected a list of at least 2"),
    "scalar-num": ("num: 5\nden: [1, 2]\n", r"key 'num': expected a list"),
    "bad-yaml": ("num: [1\nden: [1, 2]\n", r"not valid YAML: line 2, column 4"),
    "not-a-mapping": ("- 1\n- 2\n", r"top level: expected a mapping"),
    "bad-band": ("num: [1]\nden: [1, 2]\nband_hz: [4000, 1]\n", r"key 'band_hz'"),
}


@pytest.mark.parametrize("kind", sorted(BAD))
def test_bad_plant_file_names_file_and_key(tmp_path: Path, kind: str) -> None:
    text, pattern = BAD[kind]
    f = tmp_path / f"{kind}.yaml"
    f.write_text(text)
    with pytest.raises(PlantError, match=rf"{kind}\.yaml: .*{pattern}"):
        load_plant(f)


def test_missing_plant_file(tmp_path: Path) -> None:
    with pytest.raises(PlantError, match=r"nowhere\.yaml: cannot read"):
        load_plant(tmp_path / "nowhere.yaml")


def test_engineers_floats_and_any_order(tmp_path: Path) -> None:
    f = tmp_path / "p.yaml"
    f.write_text("num: [2.556e11]\nden: [2, 1.3324e4, 2.178e8, 6.944e11]\n")
    p = load_plant(f)
    assert p.order == 3
    np.testing.assert_allclose(p.den, [1, 6662, 1.089e8, 3.472e11])
    f.write_text("num: [5]\nden: [1, 5]\n")
    assert load_plant(f).dc_gain() == pytest.approx(1.0)


def test_paper_plant_file_content() -> None:
    p = load_plant(ROOT / "designs/stage-paper.yaml")
    np.testing.assert_allclose(p.num, [0, 592.8, -1.699e7, 2.556e11])
    np.testing.assert_allclose(p.den, [1, 6662, 1.089e8, 3.472e11])
    assert p.band_hz == (1.0, 4000.0)
    assert "eq. (1)" in p.source
    assert p.units == {"input": "V", "output": "V"}


@pytest.mark.parametrize("kind", ["unknown", "nan", "improper", "bad-yaml", "zero-leading-den"])
def test_cli_main_exits_2_with_one_line(tmp_path: Path, kind: str,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / f"{kind}.yaml"
    f.write_text(BAD[kind][0])
    rc = main(["design", "roots", "--plant", str(f), "--g", "0.3", "--tau-s", "2e-4"])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.count("\n") == 1 and err.startswith("hil: error: ")
    assert f"{kind}.yaml" in err


def test_cli_subprocess_no_traceback(tmp_path: Path) -> None:
    f = tmp_path / "bad.yaml"
    f.write_text(BAD["non-number"][0])
    exe = [str(HIL)] if HIL.exists() else [sys.executable, "-m", "hil.cli"]
    for args in (["design", "dpf", "--plant", str(f), "--target", "-3000,9769.9",
                  "--out", str(tmp_path / "d.yaml")],
                 ["design", "roots", "--plant", str(tmp_path / "missing.yaml"), "--g", "0.3",
                  "--tau-s", "2e-4"]):
        proc = subprocess.run(exe + args, capture_output=True, text=True, timeout=60)
        assert proc.returncode == 2
        assert "Traceback" not in proc.stderr
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1 and ("bad.yaml" in lines[0] or "missing.yaml" in lines[0])
    assert not (tmp_path / "d.yaml").exists()
