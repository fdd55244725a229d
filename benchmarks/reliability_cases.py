"""The hostile cases of the reliability issue, run through the installed ``clutchjax``
command: for each, the exit status, the stderr lines and the time taken, and whether the
outcome is what it must be (exit 0 with the correct numbers, or exit 2 with one line; a
signal: 130 with one line).

    python benchmarks/reliability_cases.py   # writes benchmarks/results/reliability_cases.json

Every case here is also a test (tests/test_reliability.py, test_file_contents.py,
test_boundary.py, test_resume.py); this script shows them the way a user meets them.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _common import write_result  # noqa: E402

EXE = shutil.which("clutchjax") or "clutchjax"


def cli(*argv, cwd, timeout=600):
    t0 = time.perf_counter()
    proc = subprocess.run([EXE, *map(str, argv)], cwd=cwd, capture_output=True, text=True, timeout=timeout)
    return proc.returncode, proc.stdout, proc.stderr, time.perf_counter() - t0


def one_line_error(rc, err):
    return rc == 2 and err.count("\n") == 1 and "Traceback" not in err


def main():
    work = Path(tempfile.mkdtemp(prefix="clutchjax-hostile-"))
    cases = []

    def record(name, ok, rc, err, seconds, note=""):
        line = err.strip().splitlines()[-1] if err.strip() else ""
        cases.append(
            {
                "case": name,
                "ok": bool(ok),
                "exit": rc,
                "stderr_last_line": line[:400],
                "stderr_lines": len(err.strip().splitlines()),
                "seconds": round(seconds, 2),
                "note": note,
            }
        )
        print(f"{'ok  ' if ok else 'FAIL'} {name}: exit {rc} in {seconds:.1f} s; {line[:160]}")

    def sweep_fw(*argv):
        rc, out, err, s = cli("sweep", "--no-thermal", *argv, "--json", cwd=work)
        return rc, ({r["speed_rpm"]: round(r["friction_work_J"]) for r in json.loads(out)} if rc == 0 else None), err, s

    # 1. resuming from another run
    sweep_fw("--speed-rpm", "1000:2000:500", "--chunk", "2", "--out", "e1")
    _, fresh, _, _ = sweep_fw("--speed-rpm", "5000:6000:500", "--chunk", "2")
    for flag in ("--force", "--resume"):
        rc, got, err, s = sweep_fw("--speed-rpm", "5000:6000:500", "--chunk", "2", "--out", "e1", flag)
        record(f"sweep 5000:6000:500 into a 1000:2000:500 folder {flag}", rc == 0 and got == fresh, rc, err, s, f"W_f {got} (fresh {fresh})")
    rc, _, err, s = cli("sweep", "--no-thermal", "--speed-rpm", "5000:6000:500", "--out", "e1", cwd=work)
    record("sweep into an existing folder without --force/--resume", one_line_error(rc, err), rc, err, s)

    # 2. damaged chunks
    rc, fresh, _, _ = sweep_fw("--speed-rpm", "5000:6000:500", "--chunk", "1", "--out", "e2")
    chunks = sorted((work / "e2" / "chunks").glob("chunk-*.npz"))
    for how in ("truncate -s 3000", "random bytes", "cp chunk 0 over chunk 2"):
        if how.startswith("truncate"):
            os.truncate(chunks[2], 3000)
        elif how == "random bytes":
            chunks[2].write_bytes(os.urandom(4000))
        else:
            shutil.copyfile(chunks[0], chunks[2])
        rc, got, err, s = sweep_fw("--speed-rpm", "5000:6000:500", "--chunk", "1", "--out", "e2", "--resume")
        record(
            f"chunk damaged ({how}), --resume",
            rc == 0 and got == fresh and "recomputing" in err,
            rc,
            err,
            s,
            [x for x in err.splitlines() if "recomputing" in x][0][:200],
        )
    (work / "o").mkdir()
    (work / "o" / "checkpoint.npz").write_bytes(os.urandom(4000))
    rc, _, err, s = cli("optimize", "--out", "o", "--steps", "1", "--knots", "4", "--no-plots", "--json", cwd=work, timeout=1200)
    record(
        "optimize with random bytes in checkpoint.npz",
        rc == 0 and "starting afresh" in err,
        rc,
        err,
        s,
        [x for x in err.splitlines() if "afresh" in x][0][:200],
    )

    # 3. sizes
    for argv in (
        ("sweep", "--no-thermal", "--speed-rpm", "5000:5500:500", "--chunk", "1000000", "--json"),
        ("sweep", "--speed-rpm", "1:12000:1e-6"),
        ("sensitivity", "--samples", "1000000000"),
        ("simulate", "--n-radial", "20001", "--n-axial", "20001"),
        ("simulate", "--thermal-dt", "1e-12"),
    ):
        rc, out, err, s = cli(*argv, cwd=work)
        ok = (rc == 0 and "chunk 1/1" in err) if "1000000" in argv else one_line_error(rc, err)
        record(" ".join(argv), ok and s < 60, rc, err, s)

    # 4. file contents
    files = {
        "deep.json": '{"engine": ' + "[" * 100000 + "]" * 100000 + "}",
        "deep.toml": "[engine]\nspeed_rpm = " + "[" * 5000 + "]" * 5000 + "\n",
        "bigint.json": '{"engine": {"speed_rpm": ' + "9" * 5000 + "}}",
        "dup.json": '{"engine": {"speed_rpm": 6000, "speed_rpm": 3000}}',
    }
    for name, text in files.items():
        (work / name).write_text(text)
        rc, _, err, s = cli("simulate", "--no-thermal", "--params", name, cwd=work)
        record(f"parameter file {name}", one_line_error(rc, err), rc, err, s)
    (work / "big_profile.json").write_text('{"family": "linear", "rate_Pa_s": ' + "9" * 400 + "}")
    (work / "far_profile.json").write_text('{"family": "tabulated", "times_s": [-1e308, 1e308], "pressures_Pa": [0, 1e6]}')
    for name in ("big_profile.json", "far_profile.json"):
        rc, _, err, s = cli("simulate", "--no-thermal", "--profile", name, cwd=work)
        record(f"profile file {name}", one_line_error(rc, err), rc, err, s)

    # 5. signals
    for after in (1.0, 4.0, 5.0):
        t0 = time.perf_counter()
        proc = subprocess.Popen([EXE, "simulate", "--t-end", "3", "--json"], cwd=work, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        time.sleep(after)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=120)
        record(
            f"SIGINT after {after:g} s of simulate --t-end 3",
            proc.returncode == 130 and err.strip() == "clutchjax: interrupted" and not out,
            proc.returncode,
            err,
            time.perf_counter() - t0,
        )
    t0 = time.perf_counter()
    proc = subprocess.Popen([EXE, "params"], cwd=work, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()
    _, err = proc.communicate(timeout=60)
    record(
        "clutchjax params into a closed pipe", err == b"" and proc.returncode in (0, -signal.SIGPIPE), proc.returncode, err.decode(), time.perf_counter() - t0
    )

    # 6. smaller
    rc, _, err, s = cli("simulate", "--dt", "6e-4", cwd=work)
    record("simulate --dt 6e-4", one_line_error(rc, err) and "--dt" in err, rc, err, s)
    (work / "stiff.toml").write_text("[shafts]\noutput_stiffness_Nm_rad = 1e8\n")
    rc, out, err, s = cli("sweep", "--no-thermal", "--speed-rpm", "6000:6000:1", "--params", "stiff.toml", "--json", cwd=work)
    record("sweep with a valid stiffness of 1e8", rc == 0 and json.loads(out)[0]["locked"] and "chosen" in err, rc, err, s)
    (work / "pairs.toml").write_text("[clutch]\nn_pairs = 2.5\n")
    rc, _, err, s = cli("simulate", "--no-thermal", "--params", "pairs.toml", cwd=work)
    record("n_pairs = 2.5 without the thermal field", one_line_error(rc, err), rc, err, s)
    rc, _, err, s = cli("sweep", "--no-thermal", "--speed-rpm", "6000:6000:1", "--out", "m", cwd=work)
    mode = oct((work / "m" / "sweep.csv").stat().st_mode & 0o777)
    umask = os.umask(0)
    os.umask(umask)
    record(f"output file mode under umask {umask:03o}", mode == oct(0o666 & ~umask), rc, err, s, f"sweep.csv mode {mode}")

    shutil.rmtree(work, ignore_errors=True)
    bad = [c["case"] for c in cases if not c["ok"]]
    print(f"{len(cases) - len(bad)} of {len(cases)} cases as they must be" + (f"; not: {bad}" if bad else ""))
    print(f"wrote {write_result('reliability_cases', {'cases': cases, 'all_ok': not bad})}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
