"""``cosim simulate`` on an FMI 3.0 FMU: the same command line as for FMI 2.0, the same results as the FMU's
FMI 2.0 edition, and pythonfmu3's start-time limit as one error line (exit 1, rows kept)."""

from __future__ import annotations

import numpy as np
import pytest

from orchestrator import read_results
from orchestrator.cli import main

CASES = {
    "eso": ["--input", "phi=0.1", "--input", "a_theta=0.5", "--stop-time", "0.3"],
    "command": ["--param", "phi_t_on=0.2", "--param", "theta_t_on=0.1", "--stop-time", "0.5"],
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_cosim_simulate_runs_an_fmi3_fmu_as_its_fmi2_edition(name, build_fmu, build_fmu3, tmp_path, capsys):
    runs = {}
    for edition, fmu in (("fmi2", build_fmu(name)), ("fmi3", build_fmu3(name))):
        out = tmp_path / f"{edition}.csv"
        assert main(["simulate", str(fmu), *CASES[name], "--step", "0.01", "-o", str(out)]) == 0, edition
        runs[edition] = read_results(out)
    assert capsys.readouterr().out.count("ok: ") == 2
    two, three = runs["fmi2"], runs["fmi3"]
    assert two.dtype.names == three.dtype.names and len(two) == len(three) > 10
    moved = [c for c in two.dtype.names[1:] if np.ptp(two[c]) > 0]
    assert moved, f"{name}: no output moves; the comparison would be weak"
    for column in two.dtype.names:
        tol = 1e-12 * max(float(np.ptp(two[column])), 1.0)
        np.testing.assert_allclose(three[column], two[column], rtol=0, atol=tol, err_msg=f"{name}.{column}")


def test_cosim_simulate_names_the_fmi3_start_time_limit(build_fmu3, tmp_path, capsys):
    out = tmp_path / "cmd.csv"
    code = main(["simulate", str(build_fmu3("command")), "--start-time", "1", "--stop-time", "1.1", "-o", str(out)])
    err = capsys.readouterr().err.strip()
    assert code == 1 and len(err.splitlines()) == 1, err
    assert "fmi3DoStep" in err and "runs from t = 0 s only" in err and "FMI 2.0 edition" in err, err
    assert out.is_file(), "the rows up to the failure are kept"
