"""Import speed of the three readers on large synthetic files (run on demand, not in CI).

    python benchmarks/bench_importers.py [rows]

Writes the files to a temporary folder, times each reader once and prints rows per second.
"""

from __future__ import annotations

import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

from scalingrheo.importers import read_lammps_logs, read_lfdem, read_table


def main(rows: int = 100_000) -> None:
    rng = np.random.default_rng(0)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        table = tmp / "big.csv"
        sigma = rng.uniform(0.1, 100, rows)
        lines = ["phi;Shear Stress [Pa];Viscosity [mPa s]"] + [f"0,5;{s:.6g};{1000 + s:.6g}".replace(".", ",") for s in sigma]
        table.write_text("\n".join(lines) + "\n")
        log = tmp / "log.lammps"
        body = "\n".join(f"{k} {50 + rng.normal():.8g} {1.0 + 0.01 * rng.normal():.8g} {0.05 * k:.6g}" for k in range(rows))
        log.write_text(f"LAMMPS (29 Sep 2021 - Update 2)\nStep v_eta_r v_sigma_star v_strain\n{body}\nLoop time of 1 on 1 procs\n")
        lf = tmp / "data_VF0.56.dat"
        body = "\n".join(f"{0.05 * k:.6g} {50 + rng.normal():.8g} 0.02 3.1 2.0" for k in range(rows))
        lf.write_text("# data in r units.\n#1: cumulated shear strain\n#2: viscosity\n#3: shear rate\n"
                      f"#4: frictional contact number\n#5: shear stress\n\n{body}\n")
        for name, call in (
            ("read_table (semicolon, decimal comma)", lambda: read_table(table)),
            ("read_lammps_logs", lambda: read_lammps_logs(log, phi=0.5)),
            ("read_lfdem", lambda: read_lfdem(lf)),
        ):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                start = time.perf_counter()
                call()
                elapsed = time.perf_counter() - start
            print(f"{name:40s} {rows} rows in {elapsed:6.2f} s  ({rows / elapsed:,.0f} rows/s)")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 100_000)
