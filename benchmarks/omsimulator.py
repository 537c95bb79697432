"""Agreement with OMSimulator: the exported SSP package run by OMSimulator's command line, against
`cosim run SCENARIO --algorithm jacobi` (OMSimulator's master is Jacobi).

Run: python benchmarks/omsimulator.py --omsimulator PATH/TO/OMSimulator [--scenarios test2,test4]

OMSimulator is built from source (docs/master.md says how; CI cannot fetch it, so no test
depends on it). For each scenario: `cosim export-ssp`, then `OMSimulator --stopTime=T
--intervals=N --resultFile=R.mat PACKAGE.ssp` (its CSV keeps 12 digits, its MAT file every
bit; without --stopTime it runs 1 s), then the Jacobi run of the package's own master. Each
recorded variable of OMSimulator's result is compared at every communication point with the
row of the same step: the largest difference, relative to the variable's largest magnitude,
and how many points differ at all. OMSimulator accumulates its time by repeated addition, so
its FMUs see times a few ulp off k h: that, not the coupling, is what the differences show.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import header
from cosim.experiments.scenario import load_scenario
from cosim.master.results import read_csv

#: The variables compared: the road, the plant's force and acceleration, the estimate.
COMPARED = ("road.z_r", "pwm.u", "plant.F_D", "plant.acc_s", "plant.acc_us",
            "observer.F_D_hat")


def read_mat(path: Path, prefix: str) -> dict[str, np.ndarray]:
    """{variable: values} of an OMSimulator MAT result (the OpenModelica format: names as a
    char matrix, dataInfo saying which table and column holds each), time included."""
    from scipy.io import loadmat

    m = loadmat(path, chars_as_strings=False)
    chars = m["name"]
    names = ["".join(chars[:, k]).strip() for k in range(chars.shape[1])]
    info, table = m["dataInfo"], m["data_2"]
    out = {}
    for k, name in enumerate(names):
        if info[0, k] in (0, 2):  # time, and the variables of the time-varying table
            idx = int(info[1, k])
            out[name.removeprefix(prefix)] = np.sign(idx) * table[abs(idx) - 1]
    return out


def compare(scenario: str, oms: Path, work: Path) -> list[str]:
    sc = load_scenario(scenario)
    ssp, mat = work / f"{scenario}.ssp", work / f"{scenario}.mat"
    cosim = [sys.executable, "-m", "cosim.cli"]
    subprocess.run([*cosim, "export-ssp", scenario, str(ssp)], check=True, capture_output=True)
    steps = round(sc.duration / sc.step)
    subprocess.run([str(oms), f"--stopTime={sc.duration!r}", f"--intervals={steps}",
                    f"--resultFile={mat}", f"--tempDir={work}", str(ssp)], check=True,
                   capture_output=True, cwd=work)
    subprocess.run([*cosim, "run", scenario, "--algorithm", "jacobi", "--no-figures", "--out",
                    str(work / "jacobi")], check=True, capture_output=True)
    ours = read_csv(work / "jacobi" / f"{scenario}.csv")
    theirs = read_mat(mat, f"{ssp.stem}.{ssp.stem}.")
    k = np.rint(theirs["time"] / sc.step).astype(int)
    rows = []
    for name in COMPARED:
        if name not in theirs or name not in (ours.dtype.names or ()):
            continue
        a, b = theirs[name], ours[name][k]
        gap = float(np.abs(a - b).max())
        scale = float(np.abs(b).max()) or 1.0
        rows.append(f"{scenario:<8} {name:<18} {gap:>10.3g} {gap / scale:>10.3g} "
                    f"{int(np.sum(a != b)):>8}/{len(a)}")
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--omsimulator", type=Path, required=True,
                    help="OMSimulator's command-line tool (schema/ beside it)")
    ap.add_argument("--scenarios", default="test2,test4")
    args = ap.parse_args()
    if not args.omsimulator.is_file():
        ap.error(f"--omsimulator: {args.omsimulator} not found")
    version = subprocess.run([str(args.omsimulator), "--version"], capture_output=True,
                             text=True).stdout.strip()
    print(header("OMSimulator against cosim run --algorithm jacobi"))
    print(f"# {version}")
    print(f"{'scenario':<8} {'variable':<18} {'max |d|':>10} {'relative':>10} "
          f"{'points differing':>17}")
    with tempfile.TemporaryDirectory(prefix="cosim-oms-") as tmp:
        for sc in args.scenarios.split(","):
            for row in compare(sc.strip(), args.omsimulator.resolve(), Path(tmp)):
                print(row)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
